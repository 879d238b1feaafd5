r"""A mixed-stress tangent for Newton iterations on slender beams.

In a displacement-based Newton iteration the section forces follow the displacements:
after a step :math:`\Delta w` they are :math:`n = C\,\Gamma(w + \Delta w)`. For a slender
fibre a straight step of a rotating element over-stretches it quadratically in the
rotation, :math:`C\,\Gamma` then carries a spurious axial force of order
:math:`EA\,\varphi^2/2`, and the geometric stiffness :math:`n \cdot \Gamma''` built from it
makes the next tangent far too stiff in the bending modes: the iteration crawls.

The mixed-integration-point (MIP) iteration of Magisano, Leonetti and Garcea (2017)
keeps the force :math:`n` at the quadrature points as an independent variable of the
*iteration* (not of the model; the converged state is the displacement solution):

.. math::

    K_{\mathrm{MIP}} = \int \Gamma'^T C\, \Gamma' + n \cdot \Gamma''
                       + (\text{bending and torsion}), \qquad
    n \leftarrow n + \alpha\,\bigl(C(\Gamma(w) + \Gamma'[\Delta w]) - n\bigr),

with the residual unchanged (the stationarity of the Hellinger-Reissner functional in
:math:`n` at fixed :math:`w` gives the displacement residual back). When
:math:`n = C\,\Gamma(w)` the tangent is the exact one.

Only the translational strain :math:`\Gamma` (stretch and shear, the stiff parts) is
treated so; the curvature parts keep their displacement form.
"""

from __future__ import annotations

import basix.ufl
import ufl
from dolfinx import fem

__all__ = ["MixedStressTangent"]


class MixedStressTangent:
    """Tangent form with independent section forces at the quadrature points.

    Args:
        system: A ``BeamSystem`` with a geometrically nonlinear model (its ``strains``,
            ``sections``, ``w``, ``v``, ``dw``, ``dx`` and ``jacobian_ufl`` are used).
    """

    def __init__(self, system) -> None:  # noqa: ANN001
        s = system
        self.system = s
        cell = s.mesh.basix_cell()
        q = s.disc.quadrature_degree
        Qv = basix.ufl.quadrature_element(cell, value_shape=(3,), scheme="default", degree=q)
        self.Q = fem.functionspace(s.mesh, Qv)
        self.n = fem.Function(self.Q, name="n")  # independent section force (uN), global frame
        self._c = fem.Function(self.Q, name="n_minus_CGamma")
        self._target = fem.Function(self.Q)
        self.direction = fem.Function(s.V, name="dw")
        t0 = s.t0
        G = s.strains.Gamma
        EA, GAs = s.sections["EA"], s.sections["GAs"]

        def C(g):  # noqa: ANN001, ANN202
            gt = ufl.dot(g, t0)
            return EA * gt * t0 + GAs * (g - gt * t0)

        points = self.Q.element.interpolation_points
        self._CG = fem.Expression(C(G), points)
        self._lin = fem.Expression(C(G + ufl.derivative(G, s.w, self.direction)), points)
        extra = ufl.inner(self._c, G) * s.dx
        self.form = fem.form(s.jacobian_ufl + ufl.derivative(ufl.derivative(extra, s.w, s.v), s.w, s.dw))

    def reset(self) -> None:
        """Set the independent force to the displacement one, ``n = C Gamma(w)`` (at the current w)."""
        self.n.interpolate(self._CG)

    def prepare(self) -> None:
        """Store ``n - C Gamma(w)`` at the current w (call before assembling :attr:`form`)."""
        self._c.interpolate(self._CG)
        self._c.x.array[:] = self.n.x.array - self._c.x.array

    def predict(self, direction) -> None:  # noqa: ANN001
        """Store the linearised force ``C (Gamma(w) + Gamma'[d])`` for a step d (PETSc vector, owned part)."""
        n = self.system.num_owned_dofs
        self.direction.x.array[:n] = direction.array_r
        self.direction.x.scatter_forward()
        self._target.interpolate(self._lin)

    def advance(self, alpha: float) -> None:
        """``n <- n + alpha (prediction - n)`` after a step of length alpha along the predicted d."""
        self.n.x.array[:] += alpha * (self._target.x.array - self.n.x.array)
