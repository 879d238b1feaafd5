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

``reissner`` with ``relative`` rotation interpolation (the objective form of Crisfield and
    Jelenic, 1999, for elements with linear rotations)
    Each element takes the rotations of its two end nodes, :math:`R_1 = R(\theta_1) B_1` and
    :math:`R_2 = R(\theta_2) B_2` (:math:`B_I` the node's base rotation, updated at a rebase),
    and the relative rotation :math:`\Phi = \log(R_1^T R_2)`; along the element
    :math:`R(\xi) = R_1 \exp(\xi \Phi)` (:math:`\xi \in [0, 1]`), so :math:`K = \Phi / L`
    and :math:`\Gamma = R^T (t_0 + u') - t_0`. The energy depends on the nodal rotation
    matrices only: it is unchanged by a superposed rigid rotation and by a rebase
    (:math:`B_I \leftarrow R(\theta_I) B_I`, :math:`\theta_I \leftarrow 0`), so it is path
    independent and conserves energy = work across rebases. The nodal rotations are
    carried as unit quaternions that move continuously from the identity (a rebase keeps
    them exactly), so an element follows its relative rotation continuously up to
    :math:`2\pi` (twist or bending of a whole turn within one element).

``truss`` (central forces only)
    :math:`\Gamma = (|t_0 + u'| - 1)\, t_0`, :math:`K = 0`; rotations are not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

from fenics_fibers.physics.rotations import (
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
    quat_rotate_back,
    rotation_matrix,
    tangent_operator,
)

__all__ = ["Strains", "MODELS", "linear_strains", "reissner_strains", "reissner_relative_strains",
           "truss_strains"]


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


def reissner_relative_strains(u, theta, t0, base, xi, length) -> Strains:  # noqa: ANN001
    """Geometrically exact strains with the objective relative-rotation interpolation.

    The rotation unknown must be linear (P1) along each element; the nodal values are
    recovered from the value and slope at the integration point. Rotations are composed
    as unit quaternions (fewer operations than matrices, so smaller kernels).

    Args:
        u: Displacement (um).
        theta: Rotation vector (rad) on top of the nodal base rotation, P1.
        t0: Unit tangent of the undeformed element (from its first to its second vertex).
        base: Nodal base rotations as unit quaternions (P1 4-vector field; (1, 0, 0, 0)
            before any rebase).
        xi: Position along the element, 0 at its first vertex and 1 at its second (DG1
            field), or the number 0.5 for the one-point rule (then no exponential is needed).
        length: Element length (um).

    Returns:
        ``Gamma = R^T (t0 + u') - t0`` with ``R = R1 exp(xi Phi)`` and ``K = Phi / L``
        (1/um), ``Phi = log(R1^T R2)``.
    """
    def ends(f):  # noqa: ANN001, ANN202
        slope = length * d_ds(f, t0)
        first = f - xi * slope
        return first, first + slope

    th1, th2 = ends(theta)
    b1, b2 = ends(base)
    q1 = quat_mul(quat_exp(th1), b1)
    q2 = quat_mul(quat_exp(th2), b2)
    # no choice of sign between q2 and -q2: the quaternions move continuously from (1, 0, 0, 0)
    # (a rebase keeps them), so the relative rotation is followed continuously up to 2 pi
    phi = quat_log(quat_mul(quat_conj(q1), q2))
    a = t0 + d_ds(u, t0)
    if isinstance(xi, float) and xi == 0.5:
        # R1 exp(Phi/2) is the rotation of the normalised quaternion mean (no exponential)
        q = q1 + q2
        back = quat_rotate_back(q, a, unit=False)
    else:
        back = quat_rotate_back(quat_mul(q1, quat_exp(xi * phi)), a)
    return Strains(Gamma=back - t0, K=phi / length)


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
