"""Shared fixtures: small networks and helpers to run the CLI."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import fenics_fibers._mpi  # noqa: F401,E402  (loads the MPI of the DOLFINx wheel first)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from fenics_fibers.network import LatticeParameters, Network, faces_from_box, generate_network  # noqa: E402


def load_benchmark(name: str, alias: str | None = None):  # noqa: ANN201
    """Import ``benchmarks/<name>.py`` as a module (registered in ``sys.modules`` as
    ``alias``, default ``fenics_fibers_<name>``, so that its dataclasses work)."""
    import importlib.util
    import sys
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        alias or f"fenics_fibers_{name}", Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def tiny_network() -> Network:
    """A 3^3-cell network, z = 3.7 (a few hundred nodes)."""
    return generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.5, seed=3))


def star_network(arms: int = 12, elements_per_fiber: int = 2, radius: float = 0.1, length: float = 5.0) -> Network:
    """A junction of ``arms`` straight fibers (FCC neighbour directions) at the origin.

    The outer ends form the vertex group ``outer``; the centre is the group ``centre``.
    """
    from fenics_fibers.network.generate import subdivide
    from fenics_fibers.network.lattice import FCC_OFFSETS

    dirs = np.concatenate([FCC_OFFSETS, -FCC_OFFSETS])[:arms].astype(float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    nodes = np.concatenate([[[0.0, 0.0, 0.0]], length * dirs])
    fibers = np.stack([np.zeros(arms, dtype=np.int64), np.arange(1, arms + 1)], axis=1)
    x, el, ef = subdivide(nodes, fibers, elements_per_fiber)
    box = np.stack([x.min(axis=0), x.max(axis=0)])
    groups = {"outer": np.arange(1, arms + 1), "centre": np.array([0])}
    return Network(nodes=x, elements=el, element_fiber=ef, fiber_radius=np.full(arms, radius), box=box,
                   groups=groups)


@pytest.fixture
def star() -> Network:
    """A degree-12 junction (see :func:`star_network`)."""
    return star_network()
