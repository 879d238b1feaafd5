r"""Strain energy density of a round, linear elastic beam, split into its four parts.

With :math:`\Gamma_t = \Gamma \cdot t_0`, :math:`\Gamma_\perp = \Gamma - \Gamma_t t_0`
and likewise for :math:`K`:

.. math::

    W = \underbrace{\tfrac12 EA\, \Gamma_t^2}_{\text{stretch } U_s}
      + \underbrace{\tfrac12 k_s G A\, |\Gamma_\perp|^2}_{\text{shear } U_{sh}}
      + \underbrace{\tfrac12 GJ\, K_t^2}_{\text{torsion } U_t}
      + \underbrace{\tfrac12 EI\, |K_\perp|^2}_{\text{bending } U_b}

(paper Eqs. 2-4 in their small-strain form). For a round section the bending and shear
parts do not depend on the orientation of the section axes, so no section frame is
needed. Change the physics here: every model and scene uses this function.
"""

from __future__ import annotations

import ufl

from fenics_fibers.physics.models import Strains

__all__ = ["ENERGY_PARTS", "energy_density"]

#: Names of the energy parts, in output order.
ENERGY_PARTS = ("stretch", "bending", "torsion", "shear")


def energy_density(strains: Strains, t0, EA, GAs, GJ, EI) -> dict[str, ufl.core.expr.Expr]:  # noqa: ANN001
    """Energy per unit reference length (uN um / um = uN) of each part.

    Args:
        strains: Material strain vectors.
        t0: Reference unit tangent.
        EA, GAs, GJ, EI: Section stiffnesses (UFL coefficients).

    Returns:
        ``{"stretch", "bending", "torsion", "shear"}`` -> UFL expression.
    """
    g_t = ufl.dot(strains.Gamma, t0)
    g_perp = strains.Gamma - g_t * t0
    k_t = ufl.dot(strains.K, t0)
    k_perp = strains.K - k_t * t0
    return {
        "stretch": 0.5 * EA * g_t**2,
        "bending": 0.5 * EI * ufl.dot(k_perp, k_perp),
        "torsion": 0.5 * GJ * k_t**2,
        "shear": 0.5 * GAs * ufl.dot(g_perp, g_perp),
    }
