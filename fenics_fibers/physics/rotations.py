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
    "quat_mul",
    "quat_conj",
    "quat_exp",
    "quat_log",
    "quat_rotate_back",
    "np_quaternion",
    "np_quat_exp",
    "np_quat_mul",
    "np_quat_matrix",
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


# Taylor coefficients in s^2 of arcsin(s)/s (up to s^12)
_ASIN = [1.0, 1 / 6, 3 / 40, 5 / 112, 35 / 1152, 63 / 2816, 231 / 13312]
# ... in x^2 of cos(x/2) and sin(x/2)/x (up to x^12)
_QC = [1.0, -1 / 8, 1 / 384, -1 / 46080, 1 / 10321920, -1 / 3715891200, 1 / 1961990553600]
_QS = [1 / 2, -1 / 48, 1 / 3840, -1 / 645120, 1 / 185794560, -1 / 81749606400, 1 / 51011754393600]


def quat_mul(p: ufl.core.expr.Expr, q: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    r"""Quaternion product :math:`p \otimes q` of 4-vectors (scalar first)."""
    pv, qv = ufl.as_vector([p[1], p[2], p[3]]), ufl.as_vector([q[1], q[2], q[3]])
    v = p[0] * qv + q[0] * pv + ufl.cross(pv, qv)
    return ufl.as_vector([p[0] * q[0] - ufl.dot(pv, qv), v[0], v[1], v[2]])


def quat_conj(q: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """Conjugate (inverse of a unit) quaternion."""
    return ufl.as_vector([q[0], -q[1], -q[2], -q[3]])


def quat_exp(theta: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    r"""Unit quaternion :math:`(\cos(x/2), \sin(x/2)\, \theta / x)` of a rotation vector."""
    x2 = ufl.dot(theta, theta)
    small = ufl.lt(x2, TAYLOR_ANGLE**2)
    x = ufl.sqrt(x2 + 1e-30)
    c = ufl.conditional(small, _series(x2, _QC), ufl.cos(x / 2))
    s = ufl.conditional(small, _series(x2, _QS), ufl.sin(x / 2) / x)
    return ufl.as_vector([c, s * theta[0], s * theta[1], s * theta[2]])


def quat_log(q: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    r"""Rotation vector of a unit quaternion: angle :math:`2 \operatorname{atan2}(|v|, q_0)`
    in :math:`[0, 2\pi)` (above :math:`\pi` when :math:`q_0 < 0`).

    :math:`\log q = 2\, v \operatorname{atan2}(|v|, q_0) / |v|` with :math:`v` the vector
    part; for :math:`|v|` below :data:`TAYLOR_ANGLE` and :math:`q_0 > 0` the factor is the
    series of :math:`\arcsin s / s` in :math:`s^2 = v \cdot v` (no 0/0 at the identity). It is
    singular at :math:`q = (-1, 0, 0, 0)` (a whole turn).
    """
    v = ufl.as_vector([q[1], q[2], q[3]])
    s2 = ufl.dot(v, v)
    s = ufl.sqrt(s2 + 1e-30)
    small = ufl.And(ufl.lt(s2, TAYLOR_ANGLE**2), ufl.gt(q[0], 0))
    factor = ufl.conditional(small, _series(s2, _ASIN), ufl.atan2(s, q[0]) / s)
    return 2 * factor * v


def quat_rotate_back(q: ufl.core.expr.Expr, a: ufl.core.expr.Expr, unit: bool = True) -> ufl.core.expr.Expr:
    """:math:`R(q)^T a` for a quaternion q (normalised here if not ``unit``) and a 3-vector a."""
    v = ufl.as_vector([q[1], q[2], q[3]])
    c = ufl.cross(v, a)
    if unit:
        return a - 2 * q[0] * c + 2 * ufl.cross(v, c)
    n2 = ufl.dot(q, q)
    return a - (2 * q[0] * c - 2 * ufl.cross(v, c)) / n2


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


def np_quaternion(rot: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit quaternions (scalar first) of rotation matrices, (..., 3, 3) -> (..., 4)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, dtype=np.float64)
    xyzw = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1).reshape(r.shape[:-2] + (4,))


def np_quat_exp(theta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit quaternions (scalar first) of rotation vectors, (..., 3) -> (..., 4)."""
    th = np.asarray(theta, dtype=np.float64)
    x = np.linalg.norm(th, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(x < 1e-4, 0.5 - x**2 / 48, np.sin(x / 2) / x)
    return np.concatenate([np.cos(x / 2), s * th], axis=-1)


def np_quat_mul(p: npt.ArrayLike, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Quaternion products p q (scalar first), (..., 4) x (..., 4) -> (..., 4)."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    w = p[..., :1] * q[..., :1] - np.sum(p[..., 1:] * q[..., 1:], axis=-1, keepdims=True)
    v = p[..., :1] * q[..., 1:] + q[..., :1] * p[..., 1:] + np.cross(p[..., 1:], q[..., 1:])
    return np.concatenate([w, v], axis=-1)


def np_quat_matrix(q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation matrices of unit quaternions (scalar first), (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def np_rotation_vector(rot: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Rotation vectors (angle in [0, pi]) of rotation matrices, (..., 3, 3) -> (..., 3)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, dtype=np.float64)
    flat = r.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(r.shape[:-2] + (3,))
