r"""Material and circular cross-sections of the fibers.

Linear elastic, isotropic fibers with a solid circular section of radius :math:`r`:

.. math::

    A = \pi r^2, \quad I = \frac{\pi r^4}{4}, \quad J = \frac{\pi r^4}{2}, \quad
    G = \frac{E}{2 (1 + \nu)}, \quad k_s = \frac{6 (1 + \nu)}{7 + 6 \nu}

(:math:`k_s` is Cowper's shear coefficient of a solid circle). The paper gives
:math:`E = 10` MPa and no Poisson ratio; we take :math:`\nu = 0.3` (a parameter). Units:
MPa = uN/um^2, um, so EA is in uN and EI in uN um^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError

__all__ = ["Material", "SectionStiffness", "section_stiffness", "shear_coefficient"]


def shear_coefficient(nu: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Cowper's shear coefficient of a solid circular section, 6(1+nu)/(7+6nu).

    Args:
        nu: Poisson ratio (dimensionless, scalar or array).

    Returns:
        The shear coefficient kappa (dimensionless, A_shear = kappa A), same shape as ``nu``.
    """
    nu = np.asarray(nu, dtype=np.float64)
    return 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)


@dataclass(frozen=True)
class Material:
    """Isotropic linear elastic fiber material.

    Args:
        E: Young's modulus in MPa (paper: 10 MPa).
        nu: Poisson ratio (the paper does not state it; 0.3 by default).
    """

    E: float = 10.0
    nu: float = 0.3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.E) and self.E > 0):
            raise InputError("Young's modulus must be positive (MPa)", field="E", value=self.E)
        if not (np.isfinite(self.nu) and -1.0 < self.nu < 0.5):
            raise InputError("Poisson ratio must be in (-1, 0.5)", field="nu", value=self.nu)

    @property
    def G(self) -> float:
        """Shear modulus E / (2 (1 + nu)), MPa."""
        return self.E / (2.0 * (1.0 + self.nu))


@dataclass(frozen=True)
class SectionStiffness:
    """Per-element section stiffnesses (arrays of one value per element).

    Attributes:
        EA: Axial stiffness, uN.
        GAs: Shear stiffness k_s G A, uN.
        GJ: Torsional stiffness, uN um^2.
        EI: Bending stiffness, uN um^2.
    """

    EA: npt.NDArray[np.float64]
    GAs: npt.NDArray[np.float64]
    GJ: npt.NDArray[np.float64]
    EI: npt.NDArray[np.float64]


def section_stiffness(radius: npt.ArrayLike, material: Material,
                      E: npt.ArrayLike | None = None, nu: npt.ArrayLike | None = None) -> SectionStiffness:
    """Section stiffnesses of solid circles.

    Args:
        radius: Radius per element, um.
        material: Default material.
        E: Optional Young's modulus per element (MPa), overriding ``material.E``.
        nu: Optional Poisson ratio per element, overriding ``material.nu``.

    Returns:
        The stiffnesses per element.
    """
    r = np.asarray(radius, dtype=np.float64)
    e = np.broadcast_to(material.E if E is None else np.asarray(E, dtype=np.float64), r.shape)
    n = np.broadcast_to(material.nu if nu is None else np.asarray(nu, dtype=np.float64), r.shape)
    g = e / (2.0 * (1.0 + n))
    area = np.pi * r**2
    inertia = np.pi * r**4 / 4.0
    return SectionStiffness(EA=e * area, GAs=shear_coefficient(n) * g * area, GJ=g * 2.0 * inertia,
                            EI=e * inertia)
