"""How far results on 1 and 2 ranks are apart, before and after the first snap-through.

The same stretch of a thin-fiber network (4^3 cells, D 100 nm, seed 1, its first snap at
25 % strain) runs on 1 rank and under ``mpiexec -n 2``. Up to the first snap every record
must agree to round-off; past it the energy descents can land on other branches, and the
spread must stay within what the README and ``meta.json`` state (measured: stress 0.6 %,
Us/Ub 4 %, probe k 4.5 % up to 35 %).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fenics_fibers.io.msh import write_msh
from fenics_fibers.network import LatticeParameters, generate_network, preset

MPIEXEC = Path(sys.executable).parent / "mpiexec"


def _stretch(net: Path, out: Path, ranks: int) -> None:
    cmd = [sys.executable, "-m", "fenics_fibers.cli", "stretch", str(net), "--max-strain", "0.35", "--probes", "6",
           "--no-fields", "--no-progress", "--out", str(out)]
    if ranks > 1:
        cmd = [str(MPIEXEC) if MPIEXEC.exists() else "mpiexec", "-n", str(ranks), *cmd]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    assert res.returncode == 0, res.stderr


def _rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_one_and_two_ranks_agree_to_round_off_before_the_first_snap_and_within_the_stated_spread_after(tmp_path):
    net = tmp_path / "net.msh"
    write_msh(generate_network(LatticeParameters(**{**preset("paper"), "cells": 4, "seed": 1, "radius": 0.05})), net)
    for ranks in (1, 2):
        _stretch(net, tmp_path / f"r{ranks}", ranks)
    meta = [json.loads((tmp_path / f"r{r}" / "meta.json").read_text()) for r in (1, 2)]
    first = [m["snaps"][0]["lam_to"] for m in meta]
    assert first[0] == pytest.approx(first[1], abs=1e-9)  # the same first snap
    assert f"{first[0]:.6g}" in meta[0]["rank_agreement"] and meta[1]["ranks"] == 2
    g1, g2 = _rows(tmp_path / "r1" / "global.csv"), _rows(tmp_path / "r2" / "global.csv")
    p1, p2 = _rows(tmp_path / "r1" / "probes.csv"), _rows(tmp_path / "r2" / "probes.csv")
    assert len(g1) == len(g2) and len(p1) == len(p2)
    after = 0
    for a, b in zip(g1, g2):
        strain, s1, s2 = float(a["strain"]), float(a["stress_MPa"]), float(b["stress_MPa"])
        if strain < first[0]:
            assert s2 == pytest.approx(s1, rel=1e-9, abs=1e-15), strain
        elif s1 > 0:
            after += 1
            assert abs(s2 - s1) < 0.03 * s1, strain
            u1, u2 = float(a["Us_over_Ub"]), float(b["Us_over_Ub"])
            assert abs(u2 - u1) < 0.15 * u1, strain
    assert after >= 4  # records past the first snap were compared
    for a, b in zip(p1, p2):
        assert (a["strain"], a["node"], a["direction"]) == (b["strain"], b["node"], b["direction"])
        k1, k2 = float(a["k_uN_per_um"]), float(b["k_uN_per_um"])
        tol = 1e-8 if float(a["strain"]) < first[0] else 0.3
        assert abs(k2 - k1) < tol * k1, (a["strain"], a["node"], k1, k2)
