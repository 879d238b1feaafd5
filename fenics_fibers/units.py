"""The one plausibility rule for lengths that enter fenics-fibers (all in micrometres).

Every length a user gives - command-line options, scene and study keys, coordinates and
radii in network files, bead radii - is checked by :func:`check_length` against the range
of its kind in :data:`LENGTH_RANGES`. A value outside it is almost always a unit slip
(``--diameter 300`` meant as nm, coordinates written in mm or nm), so it is an
:class:`~fenics_fibers.errors.InputError` naming the file, the field and the value. An expert
who means it passes ``--force-units`` on the command line (or calls
:func:`set_force_units`, or sets ``FENICS_FIBERS_FORCE_UNITS=1``): the check then warns.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

from fenics_fibers.errors import InputError

__all__ = ["LENGTH_RANGES", "check_length", "set_force_units", "units_forced"]

#: Plausible range (um) of each kind of length: fiber networks of the extracellular matrix
#: (fibrils of a few nm to fibre bundles of ~20 um, gels of ~1 um to ~1 cm).
LENGTH_RANGES: dict[str, tuple[float, float]] = {
    "fiber radius": (1e-3, 10.0),
    "fiber diameter": (2e-3, 20.0),
    "box size": (0.5, 1e4),
    "cell size": (0.1, 1e3),
    "bead radius": (1e-3, 50.0),
    "probe displacement": (1e-5, 10.0),
}

_forced = [False]


def set_force_units(flag: bool) -> None:
    """Turn implausible lengths into warnings (True) or errors (False, the default)."""
    _forced[0] = bool(flag)


def units_forced() -> bool:
    """Whether implausible lengths only warn (``--force-units`` or ``FENICS_FIBERS_FORCE_UNITS=1``)."""
    return _forced[0] or os.environ.get("FENICS_FIBERS_FORCE_UNITS", "") not in ("", "0")


def check_length(value: Any, kind: str, *, file: Any = None, field: str | None = None,
                 shown: Any = ...) -> float:
    """Check that a length in um is finite, positive and plausible for its kind.

    Args:
        value: The length in um (or an array: its smallest and largest values are checked).
        kind: A key of :data:`LENGTH_RANGES`.
        file: File named in the message.
        field: Key or option named in the message.
        shown: The value as the user gave it (default: ``value``).

    Returns:
        ``value`` as a float (the largest one for an array).

    Raises:
        InputError: Not finite or not positive; outside the range unless units are forced
            (then a warning).
    """
    import numpy as np

    arr = np.asarray(value, dtype=np.float64).ravel()
    shown = value if shown is ... else shown
    if arr.size == 0 or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise InputError(f"a {kind} must be a positive, finite length in um", file=file, field=field,
                         value=shown)
    lo, hi = LENGTH_RANGES[kind]
    small, large = float(arr.min()), float(arr.max())
    if small < lo or large > hi:
        v = small if small < lo else large
        unit = "metres or millimetres (m or mm given as um?)" if v < lo else "nanometres (nm given as um?)"
        message = (f"{v:.4g} um is not a plausible {kind} (expected {lo:g} to {hi:g} um; it looks like "
                   f"{unit}); lengths are in micrometres: pass --force-units if it is right")
        if not units_forced():
            raise InputError(message, file=file, field=field, value=shown)
        where = ": ".join(str(p) for p in (file, field) if p is not None)
        warnings.warn(f"{where + ': ' if where else ''}{v:.4g} um is outside the plausible {kind} range "
                      f"({lo:g} to {hi:g} um); accepted (--force-units)", stacklevel=2)
    return float(arr[0]) if arr.size == 1 else large
