"""Estimates of the work a run asks for, checked before any work starts.

A mistyped option can ask for work that cannot finish (``--record-every 1e-9``: 6e8
records; ``steps.count = 100000000``; ``--cells 100``: about 4e6 lattice sites and 7e7
unknowns). :func:`check_count` and :func:`check_network_size` estimate the size up front and
raise :class:`~fenics_fibers.errors.InputError` with the estimate above the hard limits of
:data:`LIMITS`, or warn above the soft ones.
"""

from __future__ import annotations

import warnings
from typing import Any

from fenics_fibers.errors import InputError

__all__ = ["LIMITS", "check_count", "check_step_count", "estimate_network_size", "check_network_size", "dofs_per_node"]

#: (warn above, refuse above) for each kind of work.
LIMITS: dict[str, tuple[float, float]] = {
    "recorded strains": (1_000, 10_000),       # the paper records 25; each record is a probe set + fields
    "load steps": (1_000, 10_000),             # recorded load values of a scene
    "continuation steps": (10_000, 100_000),   # load range / max_step: one factorisation or more each
    "lattice sites": (1e5, 5e5),               # generation: paper preset 4.6e3 (2 s), 20 cells 3.4e4 (11 s)
    "unknowns": (1e6, 1e7),                    # dofs of the beam problem (the paper preset: ~7e4)
}


def check_count(n: float, kind: str, *, file: Any = None, field: str | None = None, value: Any = ...,
                detail: str = "") -> None:
    """Refuse (or warn about) ``n`` items of work of a kind of :data:`LIMITS`.

    Args:
        n: The estimated count.
        kind: A key of :data:`LIMITS`.
        file: File named in the message.
        field: Key or option named in the message.
        value: The value the user gave (default ``n``).
        detail: Extra words for the message (e.g. what one item costs).

    Raises:
        InputError: Above the hard limit.
    """
    soft, hard = LIMITS[kind]
    value = n if value is ... else value
    extra = f"; {detail}" if detail else ""
    if n > hard:
        raise InputError(f"asks for about {n:.3g} {kind} (more than {hard:.3g}, which cannot finish in a "
                         f"reasonable time{extra})", file=file, field=field, value=value)
    if n > soft:
        where = ": ".join(str(p) for p in (file, field) if p is not None)
        warnings.warn(f"{where + ': ' if where else ''}about {n:.3g} {kind} (more than {soft:.3g}{extra}); "
                      "this will take long", stacklevel=3)


def check_step_count(span: float, max_step: float | None, *, file: Any = None, field: str = "max_step") -> None:
    """Refuse (or warn about) a largest continuation step that needs too many steps.

    Every continuation step costs at least one factorisation, so ``span / max_step`` is a
    lower bound of the work (a 4-element beam: about 5 ms a step; the paper network about
    0.4 s).

    Args:
        span: The load range the run covers (largest absolute recorded load value; strain for
            a tensile test).
        max_step: The largest step (None: no limit but the record spacing).
        file: File named in the message.
        field: The option named in the message.

    Raises:
        InputError: Above the hard limit of ``LIMITS["continuation steps"]``.
    """
    if max_step is None or not span > 0 or not max_step > 0:
        return
    check_count(abs(span) / max_step, "continuation steps", file=file, field=field, value=max_step,
                detail=f"max_step = {max_step:g} over a load range of {abs(span):g}")


def dofs_per_node(element: str = "P1P1") -> float:
    """Unknowns per network node of a discretisation label (P1P1: 6; P2: about twice as many
    nodes, as every element gains a midpoint)."""
    label = element.upper()
    disp, rot = label[:2], label[2:4]
    return (3 * (2 if disp == "P2" else 1)) + (3 * (2 if rot == "P2" else 1))


def estimate_network_size(cells: int, z: float, elements_per_fiber: int) -> dict[str, float]:
    """Size of a generated FCC network before it is generated.

    Args:
        cells: FCC cells per axis.
        z: Target mean connectivity.
        elements_per_fiber: Straight elements per fiber.

    Returns:
        ``{"sites", "fibers", "nodes"}``: lattice sites (4 per cell plus the faces), fibers
        (z sites / 2) and nodes (sites plus the nodes inside fibers), upper estimates.
    """
    sites = 4.0 * cells**3 + 6.0 * cells**2 + 3.0 * cells + 1.0
    fibers = 0.5 * z * sites
    return {"sites": sites, "fibers": fibers, "nodes": sites + fibers * max(elements_per_fiber - 1, 0)}


def check_network_size(num_nodes: int, element: str = "P1P1", *, file: Any = None,
                       field: str = "nodes") -> float:
    """Refuse (or warn about) a beam problem with too many unknowns.

    Args:
        num_nodes: Network nodes.
        element: Discretisation label.
        file: File named in the message.
        field: Field named in the message.

    Returns:
        The estimated number of unknowns.
    """
    dofs = num_nodes * dofs_per_node(element)
    check_count(dofs, "unknowns", file=file, field=field, value=num_nodes,
                detail=f"{dofs_per_node(element):g} per node with {element}")
    return dofs
