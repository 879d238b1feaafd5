r"""Beam kinematics: the strain measures of each model.

Every node carries a displacement :math:`u` and a rotation vector :math:`\theta`. With
:math:`t_0` the unit tangent of the straight reference element and :math:`(\cdot)' =
d/ds` along it, a model returns the *material* strain vectors

* :math:`\Gamma` (translational: stretch along :math:`t_0`, shear across it) and
* :math:`K` (rotational: twist along :math:`t_0`, bending across it),

both zero in the straight, unstressed reference state. The energy
(:mod:`fenics_fibers.physics.energy`) is the same function of :math:`(\Gamma, K)` for
every model, so a model is only its strain measures:

``linear`` (small-displacement Timoshenko)
    :math:`\Gamma = u' + t_0 \times \theta`, :math:`K = \theta'`.

``reissner`` (geometrically exact Simo-Reissner beam)
    :math:`\Gamma = R^T (t_0 + u') - t_0`, :math:`K = \operatorname{axial}(R^T R')`, with the
    rotation written incrementally as :math:`R = R(\Delta\theta)\, R_n`. :math:`R_n` and
    :math:`K_n = \operatorname{axial}(R_n^T R_n')` live at the quadrature points, and
    :math:`K = R_n^T T(\Delta\theta)^T \Delta\theta' + K_n`. With :math:`R_n = I`,
    :math:`K_n = 0` this is the total (rotation vector) form; rebasing
    (:meth:`RotationState.rebase`) after a converged step makes the unknown rotation an
    increment, so total rotations can exceed :math:`2\pi`.

``truss`` (central forces only)
    :math:`\Gamma = (|t_0 + u'| - 1)\, t_0`, :math:`K = 0`; rotations are not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

from fenics_fibers.physics.rotations import rotation_matrix, tangent_operator

__all__ = ["Strains", "MODELS", "linear_strains", "reissner_strains", "truss_strains"]


@dataclass
class Strains:
    """Material strain vectors of a beam model (UFL expressions)."""

    Gamma: ufl.core.expr.Expr
    K: ufl.core.expr.Expr


def d_ds(f: ufl.core.expr.Expr, t0: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """Derivative along the element tangent :math:`t_0` of a vector field."""
    return ufl.dot(ufl.grad(f), t0)


def linear_strains(u, theta, t0, Rn=None, Kn=None) -> Strains:  # noqa: ANN001
    """Small-displacement Timoshenko strains.

    Args:
        u: Displacement (um).
        theta: Rotation vector (rad).
        t0: Unit tangent of the undeformed element.
        Rn, Kn: Unused (the signature of every strain function).

    Returns:
        ``Gamma = u' + t0 x theta`` (dimensionless) and ``K = theta'`` (1/um).
    """
    return Strains(Gamma=d_ds(u, t0) + ufl.cross(t0, theta), K=d_ds(theta, t0))


def reissner_strains(u, theta, t0, Rn=None, Kn=None) -> Strains:  # noqa: ANN001
    """Geometrically exact (Reissner / Simo-Reissner) strains in the material frame.

    Args:
        u: Displacement (um).
        theta: Rotation vector (rad); the increment on top of ``Rn``.
        t0: Unit tangent of the undeformed element.
        Rn: Rotation of the base state (after a rebase), or None (total rotations).
        Kn: Curvature of the base state (1/um), material frame, or None.

    Returns:
        ``Gamma = R^T (t0 + u') - t0`` (dimensionless) and the curvature
        ``K = Rn^T T(theta)^T theta' + Kn`` (1/um).
    """
    dR = rotation_matrix(theta)
    R = dR if Rn is None else dR * Rn
    Gamma = R.T * (t0 + d_ds(u, t0)) - t0
    K = tangent_operator(theta).T * d_ds(theta, t0)
    if Rn is not None:
        K = Rn.T * K + Kn
    return Strains(Gamma=Gamma, K=K)


def truss_strains(u, theta, t0, Rn=None, Kn=None) -> Strains:  # noqa: ANN001
    """Axial (Biot) strain of a bar; no rotations.

    Args:
        u: Displacement (um).
        theta, Rn, Kn: Unused (the signature of every strain function).
        t0: Unit tangent of the undeformed element.

    Returns:
        ``Gamma = (|t0 + u'| - 1) t0`` (dimensionless) and ``K = 0``.
    """
    stretch = ufl.sqrt(ufl.dot(t0 + d_ds(u, t0), t0 + d_ds(u, t0)))
    return Strains(Gamma=(stretch - 1) * t0, K=ufl.as_vector([0, 0, 0]))


#: model name -> (strain function, uses rotations, geometrically nonlinear)
MODELS = {
    "linear": (linear_strains, True, False),
    "reissner": (reissner_strains, True, True),
    "truss": (truss_strains, False, True),
}
