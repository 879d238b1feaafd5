r"""Finite rotations by the rotation vector (exponential map), in UFL and numpy.

For a rotation vector :math:`\theta` with angle :math:`x = |\theta|` and
:math:`P = \operatorname{skew}(\theta)` (so that :math:`P v = \theta \times v`):

.. math::

    R(\theta) = I + a_1 P + a_2 P^2, \qquad
    T(\theta) = I + a_2 P + a_3 P^2,

    a_1 = \frac{\sin x}{x}, \quad a_2 = \frac{1 - \cos x}{x^2}, \quad
    a_3 = \frac{x - \sin x}{x^3}.

:math:`T` is the tangent operator: :math:`\delta R\, R^T = \operatorname{skew}(T\,
\delta\theta)`, and the material curvature of :math:`R(\theta(s))` is
:math:`K = T^T \theta'` (because :math:`R^T T = T^T`).

The coefficients are evaluated from :math:`x^2 = \theta\cdot\theta` with a Taylor
series below :math:`x = 0.1` (exact to round-off; no 0/0 at :math:`\theta = 0`, and
UFL's derivatives of a polynomial in :math:`x^2` are exact too). The exponential map is
singular at :math:`x = 2\pi, 4\pi, \ldots`; the incremental form of
:mod:`fenics_fibers.physics.models` keeps :math:`x` small.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import ufl

__all__ = [
    "np_tangent_operator",
    "skew",
    "axial",
    "rotation_coefficients",
    "rotation_matrix",
    "tangent_operator",
    "np_rotation_matrix",
    "np_rotation_vector",
]

#: Below this angle (rad) the coefficients use their Taylor series.
TAYLOR_ANGLE = 0.1


def skew(v: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """The matrix of ``v x .`` (3x3 UFL expression)."""
    return ufl.as_matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def axial(a: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """The axial vector of the skew part of a 3x3 matrix."""
    return ufl.as_vector([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]]) / 2


def _series(x2, coefs):  # noqa: ANN001, ANN202
    out = 0
    for c in reversed(coefs):
        out = out * x2 + c
    return out


# Taylor coefficients in x^2 (up to x^10): a1 = sin x / x, a2 = (1 - cos x)/x^2,
# a3 = (x - sin x)/x^3
_A1 = [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800]
_A2 = [1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800, -1 / 479001600]
_A3 = [1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800, -1 / 6227020800]


def rotation_coefficients(theta: ufl.core.expr.Expr):  # noqa: ANN201
    """UFL coefficients ``(a1, a2, a3)`` of :math:`R` and :math:`T` (see module doc)."""
    x2 = ufl.dot(theta, theta)
    small = ufl.lt(x2, TAYLOR_ANGLE**2)
    # the exact branch is never selected below TAYLOR_ANGLE; the shift keeps it finite
    x2e = x2 + 1e-30
    x = ufl.sqrt(x2e)
    a1 = ufl.conditional(small, _series(x2, _A1), ufl.sin(x) / x)
    a2 = ufl.conditional(small, _series(x2, _A2), (1 - ufl.cos(x)) / x2e)
    a3 = ufl.conditional(small, _series(x2, _A3), (x - ufl.sin(x)) / (x2e * x))
    return a1, a2, a3


def rotation_matrix(theta: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """:math:`R(\\theta)` as a UFL expression."""
    a1, a2, _ = rotation_coefficients(theta)
    p = skew(theta)
    return ufl.Identity(3) + a1 * p + a2 * p * p


def tangent_operator(theta: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """:math:`T(\\theta)` as a UFL expression."""
    _, a2, a3 = rotation_coefficients(theta)
    p = skew(theta)
    return ufl.Identity(3) + a2 * p + a3 * p * p


# ------------------------------------------------------------------ numpy side
def np_rotation_matrix(theta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation matrices of rotation vectors, shape (..., 3) -> (..., 3, 3)."""
    th, x, p = _np_skew(theta)
    with np.errstate(invalid="ignore", divide="ignore"):
        a1 = np.where(x < 1e-8, 1.0 - x**2 / 6, np.sin(x) / x)
        a2 = np.where(x < 1e-8, 0.5 - x**2 / 24, (1 - np.cos(x)) / x**2)
    return np.eye(3) + a1 * p + a2 * (p @ p)


def np_tangent_operator(theta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """T(theta) of the exponential map (d theta -> spatial rotation increment), (..., 3) -> (..., 3, 3)."""
    th, x, p = _np_skew(theta)
    with np.errstate(invalid="ignore", divide="ignore"):
        a2 = np.where(x < 1e-4, 0.5 - x**2 / 24, (1 - np.cos(x)) / x**2)
        a3 = np.where(x < 1e-4, 1 / 6 - x**2 / 120, (x - np.sin(x)) / x**3)
    return np.eye(3) + a2 * p + a3 * (p @ p)


def _np_skew(theta: npt.ArrayLike):  # noqa: ANN202
    """(theta, |theta| as (..., 1, 1), skew(theta)) for arrays of rotation vectors."""
    th = np.asarray(theta, dtype=np.float64)
    x = np.linalg.norm(th, axis=-1)[..., None, None]
    p = np.zeros(th.shape[:-1] + (3, 3))
    p[..., 0, 1], p[..., 0, 2], p[..., 1, 2] = -th[..., 2], th[..., 1], -th[..., 0]
    p[..., 1, 0], p[..., 2, 0], p[..., 2, 1] = th[..., 2], -th[..., 1], th[..., 0]
    return th, x, p


def np_rotation_vector(rot: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation vectors (angle in [0, pi]) of rotation matrices, (..., 3, 3) -> (..., 3)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, dtype=np.float64)
    flat = r.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(r.shape[:-2] + (3,))
