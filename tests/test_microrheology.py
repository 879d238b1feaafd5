"""Optical-tweezers microrheology (seed Eq. 1): fits, sign convention, fold changes, CLI.

Reference signals are built here from the force balance of a trapped bead in a
viscoelastic medium of complex modulus G* = G' + i G'':

    kappa (x_trap - x_bead) = 6 pi a G* x_bead  =>  X_bead = kappa X_trap / (kappa + 6 pi a G*),

so the expected G' and G'' are known exactly, independently of the analysis code.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from fenics_fibers.analysis.microrheology import (
    BEAD_COLUMNS,
    MEASUREMENT_COLUMNS,
    SUMMARY_COLUMNS,
    MeasurementKey,
    Trace,
    TraceFileError,
    analyse_measurement,
    bead_table,
    complex_modulus,
    effective_modulus,
    fit_harmonic,
    read_traces,
    summary_table,
    write_traces,
)
from fenics_fibers.analysis.statistics import anisotropy, fold_change, mean_se, node_anisotropies
from fenics_fibers.cli import main
from fenics_fibers.errors import InputError

KAPPA = 2e-4  # uN/um = 0.2 pN/nm
RADIUS = 1.75  # um (3.5 um beads, as in the seed)
FREQ = 2.0  # Hz
C_PA = KAPPA / (6 * math.pi * RADIUS) * 1e6  # kappa / (6 pi a) in Pa (~6.06 Pa)


def bead_phasor(x_trap: complex, g_star_pa: complex, kappa: float = KAPPA, a: float = RADIUS) -> complex:
    """X_bead = kappa X_trap / (kappa + 6 pi a G*), G* in Pa converted to MPa."""
    return kappa * x_trap / (kappa + 6 * math.pi * a * g_star_pa * 1e-6)


def synth(g_star_pa: complex, *, duration: float = 5.17, rate: float = 30.0, trap_amp: float = 1.0,
          trap_phase: float = 0.3, t_start: float = 0.0, trap_drift=(0.0,), bead_drift=(0.0,),
          noise_trap: float = 0.0, noise_bead: float = 0.0, rng=None, jitter: float = 0.0):
    """Trap and bead traces (um) at FREQ for a medium of modulus g_star_pa (Pa)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    t = t_start + np.arange(0.0, duration, 1.0 / rate)
    if jitter:
        t = t + rng.uniform(-jitter, jitter, t.size) / rate
    xt = trap_amp * np.exp(1j * trap_phase)
    xb = bead_phasor(xt, g_star_pa)
    w = 2 * math.pi * FREQ
    trap = (xt * np.exp(1j * w * t)).real + np.polyval(trap_drift[::-1], t)
    bead = (xb * np.exp(1j * w * t)).real + np.polyval(bead_drift[::-1], t)
    trap = trap + noise_trap * rng.standard_normal(t.size)
    bead = bead + noise_bead * rng.standard_normal(t.size)
    return t, trap, bead, xt, xb


def analyse(t, trap, bead, **kw):
    kw.setdefault("trap_stiffness", KAPPA)
    kw.setdefault("bead_radius", RADIUS)
    kw.setdefault("frequency", FREQ)
    return analyse_measurement(t, trap, bead, **kw)


# ---------------------------------------------------------------------- formulas
def test_eq1_hand_values():
    # kappa / (6 pi a) = 1e-5 MPa = 10 Pa; A_trap / A_bead = 4; dphi = pi/3
    g = complex_modulus(1.0, 0.25, math.pi / 3, trap_stiffness=6 * math.pi * 1e-5, bead_radius=1.0)
    assert g.real * 1e6 == pytest.approx(10.0 * (4 * 0.5 - 1), rel=1e-12)  # seed Eq. 1
    assert g.imag * 1e6 == pytest.approx(10.0 * 4 * math.sin(math.pi / 3), rel=1e-12)
    # the real part does not depend on the sign of dphi, the loss modulus does
    g_neg = complex_modulus(1.0, 0.25, -math.pi / 3, trap_stiffness=6 * math.pi * 1e-5, bead_radius=1.0)
    assert g_neg.real == pytest.approx(g.real) and g_neg.imag == pytest.approx(-g.imag)


def test_effective_modulus():
    assert effective_modulus(6 * math.pi * 1.5 * 2e-6, 1.5) == pytest.approx(2e-6, rel=1e-14)  # 2 Pa in MPa
    k = np.array([0.0, 1e-4, 3e-4])
    np.testing.assert_allclose(effective_modulus(k, 2.0), k / (12 * math.pi), rtol=1e-14)
    # consistency with the trap model: a medium of modulus G holds the bead with k = 6 pi a G,
    # and Eq. 1 applied to the resulting amplitude ratio returns the same G
    g_pa = 37.0
    xb = bead_phasor(1.0, g_pa)
    g_eq1 = complex_modulus(1.0, abs(xb), np.angle(1.0 / xb), KAPPA, RADIUS).real
    assert g_eq1 == pytest.approx(effective_modulus(6 * math.pi * RADIUS * g_pa * 1e-6, RADIUS), rel=1e-12)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InputError, match="bead_radius_um"):
            effective_modulus(1e-4, bad)
    with pytest.raises(InputError, match="k_uN_per_um"):
        effective_modulus([1e-4, math.inf], 1.0)


# ---------------------------------------------------------------------- harmonic fit
def test_fit_phase_and_amplitude_reference():
    # x = A cos(w (t - t0) + phi) with t0 the first sample: phase refers to the first sample
    t = 3.0 + np.arange(0, 4.3, 0.01)
    x = 0.7 * np.cos(2 * math.pi * FREQ * (t - 3.0) + 1.1) + 0.2
    fit = fit_harmonic(t, x, FREQ, 1)
    assert fit.amplitude_um == pytest.approx(0.7, rel=1e-12)
    assert fit.phase_rad == pytest.approx(1.1, abs=1e-12)
    assert fit.t0_s == 3.0
    assert fit.periods == pytest.approx(FREQ * (t[-1] - t[0]))
    assert fit.drift[0] == pytest.approx(0.2, abs=1e-12)


@pytest.mark.parametrize("degree,trap_drift,bead_drift", [
    (1, (0.3, 0.02), (-0.1, 0.05)),  # offset + linear drift
    (2, (0.3, 0.02, -0.004), (-0.1, 0.05, 0.006)),  # quadratic drift
])
def test_noise_free_recovery_with_drift_and_non_integer_periods(degree, trap_drift, bead_drift):
    g_true = 30.0 + 7.0j  # Pa
    t, trap, bead, xt, xb = synth(g_true, duration=5.17, trap_drift=trap_drift, bead_drift=bead_drift)
    assert abs(FREQ * (t[-1] - t[0]) % 1 - 0.5) > 0.1  # really a non-integer number of periods
    r = analyse(t, trap, bead, drift_degree=degree)
    assert r.G_Pa == pytest.approx(g_true.real, rel=1e-9)
    assert r.G_loss_Pa == pytest.approx(g_true.imag, rel=1e-9)
    assert r.trap.amplitude_um == pytest.approx(abs(xt), rel=1e-10)
    assert r.bead.amplitude_um == pytest.approx(abs(xb), rel=1e-10)
    assert r.dphi_rad == pytest.approx(np.angle(xt / xb), abs=1e-10)


def test_quadratic_drift_needs_degree_two():
    g_true = 30.0 + 7.0j
    t, trap, bead, *_ = synth(g_true, duration=5.17, bead_drift=(0.0, 0.05, 0.01))
    err1 = abs(analyse(t, trap, bead, drift_degree=1).G_Pa - g_true.real)
    err2 = abs(analyse(t, trap, bead, drift_degree=2).G_Pa - g_true.real)
    assert err2 < 1e-8 * g_true.real
    # an unmodelled drift leaks into the harmonic terms over a non-integer number of periods
    assert err1 > 1e-3 * g_true.real


def predicted_sd_pa(xt: complex, xb: complex, n: int, sigma_t: float, sigma_b: float) -> float:
    """sd of G' for white noise.

    Each phasor component has variance 2 sigma^2 / N (many periods), and
    dG* = c R (dXt / Xt - dXb / Xb) with R = Xt / Xb, c = kappa / (6 pi a).
    """
    r = abs(xt / xb)
    return C_PA * r * math.sqrt(2.0 / n) * math.hypot(sigma_t / abs(xt), sigma_b / abs(xb))


@pytest.mark.parametrize("seed", range(6))
def test_noisy_recovery_within_predicted_error(seed):
    rng = np.random.default_rng(seed)
    g_true = complex(rng.uniform(10, 80), rng.uniform(1, 10))  # Pa
    sigma_t, sigma_b = 0.005, 0.02  # um: trap readout and (poor) camera tracking noise
    t, trap, bead, xt, xb = synth(g_true, duration=5.0 + rng.uniform(0.05, 0.45), rate=30.0,
                                  trap_phase=rng.uniform(-3, 3), trap_drift=(0.1, 0.01, -0.001),
                                  bead_drift=(rng.uniform(-1, 1), 0.03, 0.004), noise_trap=sigma_t,
                                  noise_bead=sigma_b, rng=rng, jitter=0.1)
    r = analyse(t, trap, bead, drift_degree=2)
    sd = predicted_sd_pa(xt, xb, t.size, sigma_t, sigma_b)
    assert 0.005 < sd / g_true.real < 0.2  # noise that matters: a 5 sd tolerance is >= 2.5 %
    assert abs(r.G_Pa - g_true.real) < 5 * sd
    assert abs(r.G_loss_Pa - g_true.imag) < 5 * sd
    # the reported standard error estimates the same quantity (drift terms and a finite
    # sample add little); 0.6-1.6 allows for the scatter of the estimated noise level
    assert 0.6 < r.storage_se_MPa * 1e6 / sd < 1.6


def test_standard_error_matches_monte_carlo():
    g_true = 40.0 + 5.0j
    rng = np.random.default_rng(11)
    base = synth(g_true, duration=5.3, trap_drift=(0.0, 0.02), bead_drift=(0.1, -0.03))
    t, trap0, bead0 = base[:3]
    g, se = [], []
    for _ in range(400):
        trap = trap0 + 0.002 * rng.standard_normal(t.size)
        r = analyse(t, trap, bead0 + 0.004 * rng.standard_normal(t.size))
        g.append(r.G_Pa)
        se.append(r.storage_se_MPa * 1e6)
    g = np.array(g)
    # the relative sd of an sd estimated from 400 draws is ~1/sqrt(800) = 3.5 %
    assert np.std(g, ddof=1) == pytest.approx(np.mean(se), rel=0.12)
    assert abs(np.mean(g) - g_true.real) < 4 * np.std(g) / math.sqrt(g.size)


# ---------------------------------------------------------------------- sign convention
def test_phase_sign_convention_bead_lags():
    t = np.arange(0, 5.0, 1 / 100)
    w = 2 * math.pi * FREQ
    trap = np.cos(w * t)
    bead = 0.3 * np.cos(w * t - 0.4)  # the bead reaches its maximum 0.4 rad later: it lags
    r = analyse(t, trap, bead)
    assert r.dphi_rad == pytest.approx(0.4, abs=1e-10)
    assert r.bead.phase_rad - r.trap.phase_rad == pytest.approx(-0.4, abs=1e-10)
    assert r.G_Pa == pytest.approx(C_PA * (1 / 0.3 * math.cos(0.4) - 1), rel=1e-10)
    assert r.G_loss_Pa == pytest.approx(C_PA / 0.3 * math.sin(0.4), rel=1e-10) and r.G_loss_Pa > 0


def test_phase_sign_from_time_delay_and_from_dissipation():
    w = 2 * math.pi * FREQ
    t = np.arange(0, 5.0, 1 / 50)
    tau = 0.03  # s: bead(t) = 0.5 trap(t - tau)
    trap = 0.8 * np.sin(w * t + 0.9)
    bead = 0.5 * 0.8 * np.sin(w * (t - tau) + 0.9)
    assert analyse(t, trap, bead).dphi_rad == pytest.approx(w * tau, abs=1e-10)
    # a dissipative medium (G'' > 0) makes the bead lag: dphi > 0 and G_loss > 0
    t, trap, bead, xt, xb = synth(20.0 + 15.0j, rate=60.0)
    r = analyse(t, trap, bead)
    assert r.dphi_rad > 0.1 and r.G_loss_Pa == pytest.approx(15.0, rel=1e-9)


# ---------------------------------------------------------------------- fold changes, anisotropy, s.e.
def hand_rows():
    g = {  # (sample, bead): {direction: (G at strain 0, G at strain 0.1)} in Pa
        ("A", "1"): {"x": (10, 20), "y": (10, 40)},
        ("A", "2"): {"x": (20, 30), "y": (10, 30)},
        ("B", "1"): {"x": (5, 20), "y": (5, 30)},
        ("B", "2"): {"x": (10, 10), "y": (10, 25)},
        ("B", "3"): {"x": (10, 30)},  # no y: anisotropy undefined
    }
    rows = [{"sample": s, "bead_id": b, "direction": d, "strain": e, "G_Pa": v}
            for (s, b), dirs in g.items() for d, vals in dirs.items() for e, v in zip((0.0, 0.1), vals)]
    rows.append({"sample": "B", "bead_id": "4", "direction": "y", "strain": 0.1, "G_Pa": 50.0})  # no strain 0
    return rows


def test_fold_change_anisotropy_by_hand():
    with pytest.warns(UserWarning, match="no usable reference at strain 0"):
        beads = bead_table(hand_rows())
    by = {(r["sample"], r["bead_id"], r["strain"]): r for r in beads}
    assert set(BEAD_COLUMNS) <= set(beads[0])
    expected = {  # fold x, fold y, anisotropy at strain 0.1
        ("A", "1"): (2.0, 4.0, 2.0), ("A", "2"): (1.5, 3.0, 2.0),
        ("B", "1"): (4.0, 6.0, 1.5), ("B", "2"): (1.0, 2.5, 2.5), ("B", "3"): (3.0, math.nan, math.nan),
        ("B", "4"): (math.nan, math.nan, math.nan),
    }
    for (s, b), (fx, fy, an) in expected.items():
        r = by[(s, b, 0.1)]
        np.testing.assert_allclose([r["fold_change_x"], r["fold_change_y"], r["anisotropy_yx"]], [fx, fy, an],
                                   rtol=1e-14)
    for (s, b), _ in expected.items():
        if b != "4":
            assert by[(s, b, 0.0)]["fold_change_x"] == 1.0
    assert by[("A", "1", 0.0)]["anisotropy_yx"] == 1.0

    summ = {(r["level"], r["sample"], r["strain"], r["quantity"]): r for r in summary_table(beads)}
    assert set(SUMMARY_COLUMNS) == set(next(iter(summ.values())))

    def check(level, sample, q, n, mean, sem):
        r = summ[(level, sample, 0.1, q)]
        assert r["n"] == n
        assert r["mean"] == pytest.approx(mean, rel=1e-12)
        if math.isnan(sem):
            assert math.isnan(r["sem"])
        else:
            assert r["sem"] == pytest.approx(sem, rel=1e-12, abs=1e-15)

    # mean over the beads of each sample (sem = sd(ddof=1)/sqrt(n); for two values |a - b| / 2)
    check("sample", "A", "fold_change_x", 2, 1.75, 0.25)
    check("sample", "A", "fold_change_y", 2, 3.5, 0.5)
    check("sample", "A", "anisotropy_yx", 2, 2.0, 0.0)
    check("sample", "B", "fold_change_x", 3, 8 / 3, math.sqrt(7 / 3) / math.sqrt(3))  # 4, 1, 3
    check("sample", "B", "fold_change_y", 2, 4.25, 1.75)  # 6, 2.5
    check("sample", "B", "anisotropy_yx", 2, 2.0, 0.5)  # 1.5, 2.5
    # then mean +- s.e. over the two sample means (seed Fig. 1D-E)
    check("samples", "", "fold_change_x", 2, (1.75 + 8 / 3) / 2, abs(1.75 - 8 / 3) / 2)
    check("samples", "", "fold_change_y", 2, 3.875, 0.375)
    check("samples", "", "anisotropy_yx", 2, 2.0, 0.0)
    # pooled over beads
    check("beads", "", "fold_change_x", 5, 2.3, math.sqrt(((2 - 2.3) ** 2 + (1.5 - 2.3) ** 2 + (4 - 2.3) ** 2
                                                           + (1 - 2.3) ** 2 + (3 - 2.3) ** 2) / 4 / 5))
    check("beads", "", "anisotropy_yx", 4, 2.0, math.sqrt(0.5 / 3) / 2)
    check("samples", "", "G_y_Pa", 2, ((40 + 30) / 2 + (30 + 25 + 50) / 3) / 2, abs(35 - 35) / 2)
    check("samples", "", "fold_change_x", 2, 2.208333333333333, 0.4583333333333333)  # same, in decimals


def test_mean_se():
    m, se, n = mean_se([1.0, 2.0, 3.0, 4.0])
    assert (n, m) == (4, 2.5) and se == pytest.approx(math.sqrt(5 / 3) / 2, rel=1e-14)
    assert tuple(mean_se([1.0, math.nan, None, 3.0])) == (2.0, 1.0, 2)
    m, se, n = mean_se([7.0])
    assert (n, m) == (1, 7.0) and math.isnan(se)
    m, se, n = mean_se([])
    assert n == 0 and math.isnan(m) and math.isnan(se)


def test_fold_change_and_anisotropy():
    assert fold_change(3.0, 2.0) == 1.5 and math.isnan(fold_change(3.0, 0.0)) and math.isnan(fold_change(1.0, math.nan))
    assert anisotropy(4.0, 2.0) == 2.0 and math.isnan(anisotropy(4.0, -1.0)) and math.isnan(anisotropy(math.nan, 1.0))
    ani = node_anisotropies({(1, "x"): 2.0, (1, "y"): 6.0, (2, "y"): 1.0, (3, "x"): 0.0, (3, "y"): 1.0})
    assert ani == {1: 3.0}  # node 2 has no x, node 3 no positive x


def test_duplicate_measurement_rejected():
    rows = hand_rows()[:2]
    with pytest.raises(InputError, match="two measurements"):
        bead_table(rows + rows[:1])


# ---------------------------------------------------------------------- files and CLI
def truth(sample: int, bead: int, direction: str, strain: float) -> complex:
    """Known modulus (Pa): per-bead G0, stiffening 1 + 6 strain (x) and 1 + 25 strain (y); G'' = 0.2 G'."""
    g0 = 15.0 + 4.0 * bead + 3.0 * sample + (2.0 if direction == "y" else 0.0)
    g = g0 * ((1 + 6 * strain) if direction == "x" else (1 + 25 * strain))
    return complex(g, 0.2 * g)


def write_dataset(path, samples=2, beads=3, strains=(0.0, 0.1, 0.2), shuffle=True):
    rng = np.random.default_rng(5)
    traces = []
    for s in range(samples):
        for b in range(beads):
            for d in ("x", "y"):
                for e in strains:
                    t, trap, bead, *_ = synth(truth(s, b, d, e), duration=5.0 + 0.1 * b,
                                              trap_phase=rng.uniform(-3, 3), t_start=100.0 * s,
                                              trap_drift=(0.05, 0.01), bead_drift=(0.2, -0.02))
                    traces.append(Trace(MeasurementKey(f"gel{s}", f"b{b}", d, e), t, trap, bead))
    write_traces(path, traces)
    if shuffle:  # tidy rows in any order are fine
        lines = path.read_text().splitlines()
        body = lines[1:]
        rng.shuffle(body)
        path.write_text("\n".join([lines[0], *body]) + "\n")
    return traces


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_read_write_traces_round_trip(tmp_path):
    traces = write_dataset(tmp_path / "d.csv", samples=1, beads=2, strains=(0.0, 0.1))
    back = read_traces(tmp_path / "d.csv")
    assert {tr.key for tr in back} == {tr.key for tr in traces}
    ref = {tr.key: tr for tr in traces}
    for tr in back:
        np.testing.assert_allclose(tr.time_s, ref[tr.key].time_s, rtol=1e-9)
        np.testing.assert_allclose(tr.bead_um, ref[tr.key].bead_um, rtol=1e-9, atol=1e-12)


def test_cli_end_to_end(tmp_path, capsys):
    data = tmp_path / "traces.csv"
    write_dataset(data)
    out = tmp_path / "out"
    assert main(["microrheology", str(data), "--trap-stiffness", str(KAPPA), "--bead-radius", str(RADIUS),
                 "--frequency", str(FREQ), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "wrote" in printed.err and "20.0%" in printed.out  # status on stderr, the table on stdout
    meas = read_csv(out / "measurements.csv")
    assert list(meas[0]) == list(MEASUREMENT_COLUMNS) and len(meas) == 2 * 3 * 2 * 3
    for r in meas:
        g = truth(int(r["sample"][3:]), int(r["bead_id"][1:]), r["direction"], float(r["strain"]))
        assert float(r["G_Pa"]) == pytest.approx(g.real, rel=1e-7)  # noise free
        assert float(r["G_MPa"]) == pytest.approx(g.real * 1e-6, rel=1e-7)
        assert float(r["G_loss_Pa"]) == pytest.approx(g.imag, rel=1e-7)
        assert float(r["dphi_rad"]) > 0  # dissipative medium: the bead lags
    beads = read_csv(out / "beads.csv")
    assert list(beads[0]) == list(BEAD_COLUMNS) and len(beads) == 2 * 3 * 3
    for r in beads:
        e = float(r["strain"])
        s, b = int(r["sample"][3:]), int(r["bead_id"][1:])
        fx = truth(s, b, "x", e).real / truth(s, b, "x", 0).real
        fy = truth(s, b, "y", e).real / truth(s, b, "y", 0).real
        assert float(r["fold_change_x"]) == pytest.approx(fx, rel=1e-7)
        assert float(r["fold_change_y"]) == pytest.approx(fy, rel=1e-7)
        assert float(r["anisotropy_yx"]) == pytest.approx(fy / fx, rel=1e-7)
    summ = read_csv(out / "summary.csv")
    row = next(r for r in summ if r["level"] == "samples" and r["quantity"] == "anisotropy_yx"
               and float(r["strain"]) == 0.2)
    assert int(row["n"]) == 2
    # every bead has the same fold changes in truth(), so the anisotropy is exact and its s.e. zero
    assert float(row["mean"]) == pytest.approx((1 + 25 * 0.2) / (1 + 6 * 0.2), rel=1e-7)
    assert abs(float(row["sem"])) < 1e-6
    assert (out / "microrheology.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "microrheology.json").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_single_measurement_file_without_optional_columns(tmp_path, capsys):
    t, trap, bead, *_ = synth(25.0 + 2.0j)
    data = tmp_path / "one.csv"
    data.write_text("# one bead\ntime_s,trap_um,bead_um\n" + "".join(f"{a},{b},{c}\n" for a, b, c in
                                                                   zip(t, trap, bead)))
    out = tmp_path / "out"
    assert main(["microrheology", str(data), "--trap-stiffness", str(KAPPA), "--bead-radius", str(RADIUS),
                 "--frequency", "2", "--out", str(out), "--drift-degree", "0"]) == 0
    meas = read_csv(out / "measurements.csv")
    assert len(meas) == 1 and float(meas[0]["G_Pa"]) == pytest.approx(25.0, rel=1e-7)
    assert not (out / "beads.csv").exists()


GOOD_HEADER = "time_s,trap_um,bead_um,sample,bead_id,direction,strain\n"


def good_lines(n=160, f=FREQ, rate=30.0, direction="x"):
    t = np.arange(n) / rate
    w = 2 * math.pi * f
    return "".join(f"{ti:.6f},{math.cos(w * ti):.6f},{0.3 * math.cos(w * ti - 0.2):.6f},S,1,{direction},0\n"
                   for ti in t)


BAD_FILES = {
    "missing_column": ("time_s,trap_um,sample\n0,1,S\n", "bead_um"),
    "non_numeric": (GOOD_HEADER + "0,1,0.3,S,1,x,0\n0.033,abc,0.3,S,1,x,0\n", "trap_um (line 3) = 'abc'"),
    "non_finite": (GOOD_HEADER + "0,1,nan,S,1,x,0\n", "bead_um (line 2) = 'nan'"),
    "empty_value": (GOOD_HEADER + "0,1,,S,1,x,0\n", "bead_um (line 2)"),
    "bad_strain": (GOOD_HEADER + "0,1,0.3,S,1,x,eleven\n", "strain (line 2) = 'eleven'"),
    "bad_direction": (GOOD_HEADER + "0,1,0.3,S,1,z,0\n", "direction (line 2) = 'z'"),
    "short_row": (GOOD_HEADER + "0,1,0.3\n", "line 2"),
    "no_rows": (GOOD_HEADER, "no data rows"),
    "empty": ("", "empty file"),
    "repeated_time": (GOOD_HEADER + good_lines() + good_lines(), "repeated time"),
    "few_samples_per_period": (GOOD_HEADER + good_lines(f=10.0), "samples per period"),
    "too_short": (GOOD_HEADER + good_lines(n=12), "periods"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_raise_input_error(tmp_path, name):
    text, needle = BAD_FILES[name]
    path = tmp_path / f"{name}.csv"
    path.write_text(text)
    freq = 10.0 if name == "few_samples_per_period" else FREQ
    with pytest.raises(TraceFileError) as info:
        from fenics_fibers.analysis.microrheology import run_microrheology

        run_microrheology(path, tmp_path / "out", trap_stiffness=KAPPA, bead_radius=RADIUS, frequency=freq)
    msg = str(info.value)
    assert needle in msg and str(path) in msg
    assert not (tmp_path / "out").exists()  # nothing written on bad input


def test_wrong_frequency_is_detected(tmp_path):
    t, trap, bead, *_ = synth(25.0, duration=5.17, rate=30.0, noise_trap=0.002, noise_bead=0.005)
    with pytest.raises(TraceFileError, match="does not oscillate at 3 Hz"):
        analyse(t, trap, bead, frequency=3.0)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(TraceFileError, match="no such file"):
        read_traces(tmp_path / "nope.csv")
    with pytest.raises(TraceFileError, match="is a folder"):
        read_traces(tmp_path)


@pytest.mark.parametrize("option,value,needle", [
    ("--trap-stiffness", "0", "--trap-stiffness = 0.0: must be > 0"),
    ("--trap-stiffness", "-1e-4", "--trap-stiffness = -0.0001: must be > 0"),
    ("--trap-stiffness", "abc", "--trap-stiffness = 'abc': not a number"),
    ("--bead-radius", "0", "--bead-radius = 0.0"),
    ("--bead-radius", "nan", "--bead-radius = 'nan': must be finite"),
    ("--frequency", "-2", "--frequency = -2.0"),
    ("--drift-degree", "1.5", "--drift-degree = '1.5': not an integer"),
])
def test_cli_bad_parameters(tmp_path, capsys, option, value, needle):
    data = tmp_path / "d.csv"
    data.write_text(GOOD_HEADER + good_lines())
    args = {"--trap-stiffness": str(KAPPA), "--bead-radius": str(RADIUS), "--frequency": "2"}
    args[option] = value
    argv = ["microrheology", str(data), "--out", str(tmp_path / "out")]
    for k, v in args.items():
        argv += [f"{k}={v}"]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "out").exists()


def test_cli_missing_file_exit_2(tmp_path, capsys):
    assert main(["microrheology", str(tmp_path / "none.csv"), "--trap-stiffness", "1e-4",
                 "--bead-radius", "1", "--frequency", "2", "--out", str(tmp_path / "o")]) == 2
    assert "none.csv: no such file" in capsys.readouterr().err


def test_cli_subprocess_bad_input_one_line(tmp_path):
    data = tmp_path / "d.csv"
    data.write_text("time_s,trap_um\n0,1\n")
    res = subprocess.run([sys.executable, "-m", "fenics_fibers.cli", "microrheology", str(data),
                          "--trap-stiffness", "2e-4", "--bead-radius", "1.75", "--frequency", "2",
                          "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 2, res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, res.stderr
    assert "microrheology: error:" in lines[0] and str(data) in lines[0] and "bead_um" in lines[0]
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_no_dolfinx_import():
    code = ("import sys, fenics_fibers.analysis.microrheology, fenics_fibers.cli.cmd_microrheology; "
            "print(any(m.split('.')[0] in ('dolfinx', 'ufl', 'petsc4py') for m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.stdout.strip() == "False", res.stderr


def test_bead_warning_for_tiny_amplitude():
    # a very stiff medium: the bead barely moves
    t, trap, bead, *_ = synth(1e5, noise_bead=0.005, rng=np.random.default_rng(1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        analyse(t, trap, bead)
    assert any("G is unreliable" in str(w.message) for w in caught)
