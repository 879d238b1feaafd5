"""Named generator presets.

``paper`` is calibrated to the paper (Koren et al., Methods 2.2.1): see
``docs/network-preset.md`` for the table "seed vs preset" and the reasons.
"""

from __future__ import annotations

from typing import Any

from fenics_fibers.errors import InputError

__all__ = ["PRESETS", "preset"]

PRESETS: dict[str, dict[str, Any]] = {
    # 10^3 cells of 9.5 um: 95 um box; z = 3.7 gives ~11.5k nodes / ~14.9k elements
    # (paper: ~12,000 / ~14,400); fiber lengths 1-14 um, mean 7.7 um (paper: 1-17, ~7).
    "paper": {"cells": 10, "cell_size": 9.5, "jitter": 4.0, "min_fiber_length": 1.0,
              "elements_per_fiber": 2, "radius": 0.15},
    # the prototype network of the notes (8^3 cells of 5 um, jitter 3.5 um)
    "small": {"cells": 8, "cell_size": 5.0, "jitter": 3.5, "min_fiber_length": 0.0,
              "elements_per_fiber": 2, "radius": 0.15},
    # the literal reading of "19 x 19 x 19 FCC units" with a 95 um box (5 um cells)
    "lattice19": {"cells": 19, "cell_size": 5.0, "jitter": 3.5, "min_fiber_length": 0.0,
                  "elements_per_fiber": 2, "radius": 0.15},
    # a tiny network for tests and quick demos
    "tiny": {"cells": 3, "cell_size": 5.0, "jitter": 1.5, "min_fiber_length": 0.0,
             "elements_per_fiber": 2, "radius": 0.15},
}


def preset(name: str) -> dict[str, Any]:
    """Generator parameters of a named preset (a copy).

    Raises:
        InputError: Unknown preset name.
    """
    if name not in PRESETS:
        raise InputError(f"unknown preset (choose from {', '.join(PRESETS)})", field="preset", value=name)
    return dict(PRESETS[name])
