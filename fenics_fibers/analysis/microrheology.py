"""Optical-tweezers microrheology: local shear modulus from trap and bead traces (paper Eq. 1).

The trap is oscillated along one axis at frequency ``f`` and the bead follows it. Both
time series are fitted by linear least squares with

    x(t) = a cos(w (t - t0)) + b sin(w (t - t0)) + sum_k c_k P_k(tau),   w = 2 pi f,

where ``P_k`` are Legendre polynomials of the rescaled time ``tau`` in [-1, 1] (offset and
drift up to ``drift_degree``, default 1) and ``t0`` is the first time of the measurement.
The fit works for any (non-integer) number of periods and separates slow drift from the
oscillation. The complex amplitude (phasor) is ``X = a - i b``, so that
``x(t) = Re{X exp(i w (t - t0))} + drift = A cos(w (t - t0) + phi) + drift`` with
``A = |X|`` and ``phi = arg X``.

Sign convention: ``dphi = phi_trap - phi_bead = arg(X_trap / X_bead)``, in (-pi, pi]. A bead
that lags the trap (it reaches its maximum later) has ``dphi > 0``; a passive dissipative
medium gives ``dphi > 0`` and a positive loss modulus. With the force balance of a bead in
the trap and in a viscoelastic medium of complex modulus ``G* = G' + i G''``,

    kappa (x_trap - x_bead) = 6 pi a G* x_bead   =>   X_bead = kappa X_trap / (kappa + 6 pi a G*),

so ``G* = kappa / (6 pi a) (A_trap / A_bead exp(i dphi) - 1)`` and the paper's Eq. 1 is its real
part, ``G = G'``. Units: kappa in uN/um, a in um, so kappa / (6 pi a) is in uN/um^2 = MPa;
the tables report G in Pa (1 MPa = 1e6 Pa).

Fold changes are taken per bead and direction against the same bead and direction at
strain 0; the Y/X anisotropy of a bead is ``fold_change_y / fold_change_x`` (y is the
stretch axis, as in the paper). Summaries follow the paper's Fig. 1D-E: mean over the beads of a
sample, then mean +- standard error over samples (the pooled mean +- s.e. over all beads
is reported too).

Everything here is numpy + matplotlib (no DOLFINx). The CSV format is described in
``docs/microrheology.md``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fenics_fibers.analysis.statistics import anisotropy, fold_change, mean_se
from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import atomic_path, ensure_dir, write_text

__all__ = [
    "TraceFileError",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "DIRECTIONS",
    "PA_PER_MPA",
    "MeasurementKey",
    "Trace",
    "HarmonicFit",
    "MeasurementResult",
    "effective_modulus",
    "complex_modulus",
    "fit_harmonic",
    "analyse_measurement",
    "analyse_traces",
    "read_traces",
    "write_traces",
    "bead_table",
    "summary_table",
    "write_csv",
    "plot_summary",
    "run_microrheology",
    "MEASUREMENT_COLUMNS",
    "BEAD_COLUMNS",
    "SUMMARY_COLUMNS",
]

REQUIRED_COLUMNS = ("time_s", "trap_um", "bead_um")
"""Columns every trace file has: time in s, trap and bead positions along the oscillation axis in um."""

OPTIONAL_COLUMNS = ("sample", "bead_id", "direction", "strain")
"""Columns that identify a measurement in a tidy multi-measurement file."""

DIRECTIONS = ("x", "y")
"""Allowed oscillation directions: y is the stretch (tensile) axis, x the perpendicular one."""

PA_PER_MPA = 1.0e6
"""Pascal per megapascal (MPa = uN/um^2, the package's stress unit)."""


class TraceFileError(InputError):
    """A microrheology trace file, a measurement in it or an analysis parameter is invalid."""


# ---------------------------------------------------------------------- data types
@dataclass(frozen=True, order=True)
class MeasurementKey:
    """What identifies one measurement (one bead, one direction, one strain, one sample).

    Attributes:
        sample: Gel sample label ("" if the file has no ``sample`` column).
        bead_id: Bead label, unique within a sample ("" if absent).
        direction: Oscillation axis, ``"x"`` or ``"y"`` ("" if absent).
        strain: Engineering strain of the gel as a fraction (0.11 = 11 %); 0 if absent.
    """

    sample: str = ""
    bead_id: str = ""
    direction: str = ""
    strain: float = 0.0

    def label(self) -> str:
        """Short human-readable name, for messages."""
        parts = []
        if self.sample:
            parts.append(f"sample {self.sample}")
        if self.bead_id:
            parts.append(f"bead {self.bead_id}")
        if self.direction:
            parts.append(self.direction)
        parts.append(f"strain {self.strain:g}")
        return ", ".join(parts)


@dataclass(frozen=True)
class Trace:
    """The time series of one measurement.

    Attributes:
        key: Which measurement this is.
        time_s: Sample times in s (strictly increasing).
        trap_um: Trap position along the oscillation axis in um.
        bead_um: Bead position along the same axis in um.
        line: Line of the file where the measurement first appears (0 if not from a file).
    """

    key: MeasurementKey
    time_s: np.ndarray
    trap_um: np.ndarray
    bead_um: np.ndarray
    line: int = 0


@dataclass(frozen=True)
class HarmonicFit:
    """Least-squares fit of ``a cos(w (t - t0)) + b sin(w (t - t0)) + drift polynomial``.

    Attributes:
        frequency_hz: The fitted frequency f in Hz (w = 2 pi f).
        t0_s: Phase reference time in s (the first sample time).
        phasor: Complex amplitude ``X = a - i b`` in um: ``x = Re{X exp(i w (t - t0))} + drift``.
        covariance: 2x2 covariance of ``(Re X, Im X)`` in um^2 (white-noise estimate).
        drift: Legendre coefficients (offset first) of the drift in um, in rescaled time.
        rms_residual_um: Root mean square of the fit residual in um.
        n_samples: Number of samples.
        periods: Number of periods covered, ``f (t_last - t_first)`` (need not be an integer).
        samples_per_period: ``1 / (f * median sampling interval)``.
    """

    frequency_hz: float
    t0_s: float
    phasor: complex
    covariance: np.ndarray
    drift: np.ndarray
    rms_residual_um: float
    n_samples: int
    periods: float
    samples_per_period: float

    @property
    def amplitude_um(self) -> float:
        """Oscillation amplitude ``A = |X|`` in um."""
        return float(abs(self.phasor))

    @property
    def phase_rad(self) -> float:
        """Phase ``phi = arg X`` in rad, in (-pi, pi]: ``x = A cos(w (t - t0) + phi)``."""
        return float(np.angle(self.phasor))

    @property
    def amplitude_se_um(self) -> float:
        """Standard error of the amplitude in um (linearised, white noise)."""
        g = np.array([self.phasor.real, self.phasor.imag]) / max(abs(self.phasor), np.finfo(float).tiny)
        return float(math.sqrt(max(g @ self.covariance @ g, 0.0)))

    @property
    def snr(self) -> float:
        """Amplitude over its standard error (inf for a noise-free signal)."""
        se = self.amplitude_se_um
        return math.inf if se == 0.0 else self.amplitude_um / se


@dataclass(frozen=True)
class MeasurementResult:
    """Amplitudes, phases and modulus of one measurement.

    Attributes:
        key: Which measurement.
        trap: Harmonic fit of the trap position.
        bead: Harmonic fit of the bead position.
        trap_stiffness: kappa in uN/um.
        bead_radius: a in um.
        modulus_MPa: Complex modulus ``G* = G' + i G''`` in MPa; ``G'`` is the paper's Eq. 1.
        storage_se_MPa: Standard error of ``G'`` in MPa (from the fit covariances).
        loss_se_MPa: Standard error of ``G''`` in MPa.
    """

    key: MeasurementKey
    trap: HarmonicFit
    bead: HarmonicFit
    trap_stiffness: float
    bead_radius: float
    modulus_MPa: complex
    storage_se_MPa: float
    loss_se_MPa: float

    @property
    def dphi_rad(self) -> float:
        """Phase difference ``phi_trap - phi_bead`` in rad, in (-pi, pi]; > 0 when the bead lags."""
        return float(np.angle(self.trap.phasor / self.bead.phasor))

    @property
    def amplitude_ratio(self) -> float:
        """``A_trap / A_bead`` (dimensionless)."""
        return self.trap.amplitude_um / self.bead.amplitude_um

    @property
    def G_MPa(self) -> float:
        """Storage modulus G (paper Eq. 1) in MPa."""
        return float(self.modulus_MPa.real)

    @property
    def G_Pa(self) -> float:
        """Storage modulus G (paper Eq. 1) in Pa."""
        return self.G_MPa * PA_PER_MPA

    @property
    def G_loss_Pa(self) -> float:
        """Loss modulus G'' (imaginary part of G*) in Pa; > 0 for a passive medium."""
        return float(self.modulus_MPa.imag) * PA_PER_MPA

    def as_row(self) -> dict[str, Any]:
        """The row of the per-measurement table (see :data:`MEASUREMENT_COLUMNS`)."""
        k = self.key
        return {
            "sample": k.sample, "bead_id": k.bead_id, "direction": k.direction, "strain": k.strain,
            "n_samples": self.trap.n_samples, "periods": self.trap.periods,
            "samples_per_period": self.trap.samples_per_period,
            "A_trap_um": self.trap.amplitude_um, "A_trap_se_um": self.trap.amplitude_se_um,
            "phase_trap_rad": self.trap.phase_rad,
            "A_bead_um": self.bead.amplitude_um, "A_bead_se_um": self.bead.amplitude_se_um,
            "phase_bead_rad": self.bead.phase_rad,
            "dphi_rad": self.dphi_rad, "amplitude_ratio": self.amplitude_ratio,
            "G_MPa": self.G_MPa, "G_Pa": self.G_Pa, "G_se_Pa": self.storage_se_MPa * PA_PER_MPA,
            "G_loss_Pa": self.G_loss_Pa, "G_loss_se_Pa": self.loss_se_MPa * PA_PER_MPA,
            "rms_residual_trap_um": self.trap.rms_residual_um,
            "rms_residual_bead_um": self.bead.rms_residual_um,
        }


MEASUREMENT_COLUMNS = (
    "sample", "bead_id", "direction", "strain", "n_samples", "periods", "samples_per_period",
    "A_trap_um", "A_trap_se_um", "phase_trap_rad", "A_bead_um", "A_bead_se_um", "phase_bead_rad",
    "dphi_rad", "amplitude_ratio", "G_MPa", "G_Pa", "G_se_Pa", "G_loss_Pa", "G_loss_se_Pa",
    "rms_residual_trap_um", "rms_residual_bead_um",
)
"""Columns of ``measurements.csv`` (one row per measurement)."""

BEAD_COLUMNS = (
    "sample", "bead_id", "strain", "G_x_Pa", "G_y_Pa", "G0_x_Pa", "G0_y_Pa",
    "fold_change_x", "fold_change_y", "anisotropy_yx",
)
"""Columns of ``beads.csv`` (one row per sample, bead and strain)."""

SUMMARY_COLUMNS = ("level", "sample", "strain", "quantity", "n", "mean", "sem")
"""Columns of ``summary.csv``; ``level`` is ``sample`` (over the beads of one sample),
``samples`` (over the per-sample means) or ``beads`` (pooled over all beads)."""

SUMMARY_QUANTITIES = ("G_x_Pa", "G_y_Pa", "fold_change_x", "fold_change_y", "anisotropy_yx")


# ---------------------------------------------------------------------- validation
def _number(value: Any, field: str, *, file: Any = None, positive: bool = False,
            minimum: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TraceFileError("must be a number", file=file, field=field, value=value) from None
    if not math.isfinite(v):
        raise TraceFileError("must be a finite number", file=file, field=field, value=value)
    if positive and v <= 0:
        raise TraceFileError("must be > 0", file=file, field=field, value=value)
    if minimum is not None and v < minimum:
        raise TraceFileError(f"must be >= {minimum:g}", file=file, field=field, value=value)
    return v


def _degree(value: Any, file: Any = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0 or value > 10:
        raise TraceFileError("must be an integer between 0 and 10", file=file, field="drift_degree",
                             value=value)
    return int(value)


# ---------------------------------------------------------------------- formulas
def effective_modulus(k_uN_per_um: npt.ArrayLike, bead_radius_um: float) -> np.ndarray | float:
    """Shear modulus of a continuum from the stiffness of a bead embedded in it: ``G = k / (6 pi a)``.

    A rigid sphere of radius ``a`` displaced in an incompressible elastic continuum of shear
    modulus ``G`` feels the restoring stiffness ``k = 6 pi a G`` (the elastic analogue of
    Stokes drag); this inverts it, e.g. for simulated bead probes in a fiber network.

    Args:
        k_uN_per_um: Bead stiffness(es) in uN/um (= N/m); scalar or array, finite.
        bead_radius_um: Bead radius ``a`` in um (> 0).

    Returns:
        G in MPa (uN/um^2), with the shape of ``k_uN_per_um`` (a float for a scalar).

    Raises:
        TraceFileError: If the radius is not > 0 or a stiffness is not finite.
    """
    a = _number(bead_radius_um, "bead_radius_um", positive=True)
    k = np.asarray(k_uN_per_um, dtype=float)
    if not np.all(np.isfinite(k)):
        bad = k[~np.isfinite(k)].ravel()[0] if k.ndim else float(k)
        raise TraceFileError("stiffness must be finite", field="k_uN_per_um", value=float(bad))
    g = k / (6.0 * math.pi * a)
    return float(g) if g.ndim == 0 else g


def complex_modulus(amplitude_trap_um: npt.ArrayLike, amplitude_bead_um: npt.ArrayLike,
                    dphi_rad: npt.ArrayLike, trap_stiffness: float,
                    bead_radius: float) -> np.ndarray | complex:
    """Complex modulus ``G* = kappa / (6 pi a) (A_trap / A_bead exp(i dphi) - 1)``; Eq. 1 is its real part.

    Args:
        amplitude_trap_um: Trap oscillation amplitude ``A_trap`` in um.
        amplitude_bead_um: Bead oscillation amplitude ``A_bead`` in um (> 0).
        dphi_rad: ``phi_trap - phi_bead`` in rad (> 0 when the bead lags the trap).
        trap_stiffness: Trap stiffness ``kappa`` in uN/um (> 0).
        bead_radius: Bead radius ``a`` in um (> 0).

    Returns:
        ``G* = G' + i G''`` in MPa (complex; an array for array input).
    """
    kappa = _number(trap_stiffness, "trap_stiffness", positive=True)
    a = _number(bead_radius, "bead_radius", positive=True)
    ratio = np.asarray(amplitude_trap_um, dtype=float) / np.asarray(amplitude_bead_um, dtype=float)
    g = kappa / (6.0 * math.pi * a) * (ratio * np.exp(1j * np.asarray(dphi_rad, dtype=float)) - 1.0)
    return complex(g) if np.ndim(g) == 0 else g


# ---------------------------------------------------------------------- fitting
def fit_harmonic(time_s: npt.ArrayLike, signal_um: npt.ArrayLike, frequency_hz: float,
                 drift_degree: int = 1, *, min_samples_per_period: float = 4.0, min_periods: float = 1.0,
                 name: str = "signal", file: Any = None) -> HarmonicFit:
    """Amplitude and phase of a signal at a known frequency, with offset and polynomial drift.

    Linear least squares on the columns ``cos(w (t - t0))``, ``sin(w (t - t0))`` and the
    Legendre polynomials ``P_0 .. P_d`` of the time rescaled to [-1, 1]; any number of
    periods (not necessarily an integer) and irregular sampling are fine.

    Args:
        time_s: Sample times in s, strictly increasing.
        signal_um: Positions in um, same length.
        frequency_hz: Oscillation frequency f in Hz (> 0).
        drift_degree: Degree d of the drift polynomial (0 = offset only; default 1 = offset + linear).
        min_samples_per_period: Refuse data with fewer samples per period (median interval).
        min_periods: Refuse data covering fewer periods.
        name: Column name used in error messages.
        file: File name used in error messages.

    Returns:
        The :class:`HarmonicFit` (phasor ``X = a - i b`` in um, its covariance, residual, ...).

    Raises:
        TraceFileError: Non-finite values, non-increasing time, too few samples per period,
            too few periods, or too few samples for the number of parameters.
    """
    f = _number(frequency_hz, "frequency", file=file, positive=True)
    d = _degree(drift_degree, file=file)
    t = np.asarray(time_s, dtype=float).ravel()
    x = np.asarray(signal_um, dtype=float).ravel()
    if t.shape != x.shape:
        raise TraceFileError(f"{t.size} times but {x.size} values", file=file, field=name)
    for arr, col in ((t, "time_s"), (x, name)):
        if not np.all(np.isfinite(arr)):
            raise TraceFileError("values must be finite", file=file, field=col,
                                 value=float(arr[~np.isfinite(arr)][0]))
    p = 3 + d
    if t.size < max(2 * p, 4):
        raise TraceFileError(f"too few samples ({t.size}) for {p} fit parameters (need >= {max(2 * p, 4)})",
                             file=file, field=name, value=t.size)
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise TraceFileError("time must be strictly increasing", file=file, field="time_s",
                             value=float(t[i + 1]))
    spp = 1.0 / (f * float(np.median(dt)))
    if spp < min_samples_per_period:
        raise TraceFileError(f"only {spp:.3g} samples per period at {f:g} Hz "
                             f"(need >= {min_samples_per_period:g}); sample faster or check the frequency",
                             file=file, field="time_s", value=float(np.median(dt)))
    span = float(t[-1] - t[0])
    periods = f * span
    if periods < min_periods:
        raise TraceFileError(f"covers only {periods:.3g} periods at {f:g} Hz (need >= {min_periods:g})",
                             file=file, field="time_s", value=span)
    w = 2.0 * math.pi * f
    phase = w * (t - t[0])
    tau = (t - 0.5 * (t[0] + t[-1])) / (0.5 * span)
    m = np.column_stack([np.cos(phase), np.sin(phase), np.polynomial.legendre.legvander(tau, d)])
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    if s[-1] <= 1e-10 * s[0]:
        raise TraceFileError("oscillation and drift cannot be separated (degenerate fit)", file=file,
                             field=name)
    coef = vt.T @ ((u.T @ x) / s)
    resid = x - m @ coef
    rss = float(resid @ resid)
    dof = t.size - p
    cov_ab = (rss / dof) * (vt.T[:2] / s**2) @ vt.T[:2].T  # (a, b) block of s^2 (M^T M)^-1
    # X = a - i b: cov(Re X, Im X) = J cov(a, b) J^T with J = diag(1, -1)
    jac = np.diag([1.0, -1.0])
    return HarmonicFit(frequency_hz=f, t0_s=float(t[0]), phasor=complex(coef[0], -coef[1]),
                       covariance=jac @ cov_ab @ jac, drift=coef[2:].copy(),
                       rms_residual_um=math.sqrt(rss / t.size), n_samples=int(t.size), periods=periods,
                       samples_per_period=spp)


def _modulus_se(trap: HarmonicFit, bead: HarmonicFit, c: float) -> tuple[float, float]:
    """Linearised standard errors of G' and G'' (MPa) from the phasor covariances (independent noise)."""
    r = trap.phasor / bead.phasor
    var_re = var_im = 0.0
    for fit, sign in ((trap, 1.0), (bead, -1.0)):
        w = sign * c * r / fit.phasor  # dG* = w dX
        g_re = np.array([w.real, -w.imag])  # d Re(w dX) / d(Re X, Im X)
        g_im = np.array([w.imag, w.real])
        var_re += g_re @ fit.covariance @ g_re
        var_im += g_im @ fit.covariance @ g_im
    return math.sqrt(max(var_re, 0.0)), math.sqrt(max(var_im, 0.0))


def analyse_measurement(time_s: npt.ArrayLike, trap_um: npt.ArrayLike, bead_um: npt.ArrayLike, *,
                        trap_stiffness: float, bead_radius: float, frequency: float, drift_degree: int = 1,
                        min_samples_per_period: float = 4.0, key: MeasurementKey | None = None,
                        file: Any = None, min_trap_snr: float = 3.0) -> MeasurementResult:
    """Fit trap and bead traces at ``frequency`` and evaluate the paper's Eq. 1.

    Args:
        time_s: Sample times in s.
        trap_um: Trap position in um.
        bead_um: Bead position in um.
        trap_stiffness: kappa in uN/um (> 0); 1 pN/nm = 1e-3 uN/um.
        bead_radius: a in um (> 0).
        frequency: Oscillation frequency in Hz (> 0).
        drift_degree: Degree of the drift polynomial (default 1).
        min_samples_per_period: Minimum samples per period (default 4).
        key: Measurement identity (for the result and for messages).
        file: File name for messages.
        min_trap_snr: The trap amplitude must exceed this many standard errors (else the
            frequency is probably wrong).

    Returns:
        The :class:`MeasurementResult` (G in MPa and Pa, G'', amplitudes, phases, errors).

    Raises:
        TraceFileError: Bad parameters or traces, or no oscillation of the trap at ``frequency``.
    """
    kappa = _number(trap_stiffness, "trap_stiffness", file=file, positive=True)
    a = _number(bead_radius, "bead_radius", file=file, positive=True)
    from fenics_fibers.units import check_length

    check_length(a, "bead radius", field="bead_radius")
    key = key or MeasurementKey()
    where = "" if key == MeasurementKey() else f" ({key.label()})"
    kw = dict(min_samples_per_period=min_samples_per_period, file=file)
    trap = fit_harmonic(time_s, trap_um, frequency, drift_degree, name="trap_um" + where, **kw)
    bead = fit_harmonic(time_s, bead_um, frequency, drift_degree, name="bead_um" + where, **kw)
    for fit, signal, what in ((trap, trap_um, "trap"), (bead, bead_um, "bead")):
        # a constant (or all-zero) signal fits an amplitude of round-off size, which Eq. 1
        # turns into moduli of 1e16 Pa or -c: refuse it rather than report it
        scale = float(np.max(np.abs(np.asarray(signal, dtype=np.float64)))) if np.size(signal) else 0.0
        if not fit.amplitude_um > 1e-9 * scale or fit.amplitude_um == 0.0:
            raise TraceFileError(f"the {what} signal does not oscillate (constant: fitted amplitude "
                                 f"{fit.amplitude_um:.3g} um); G is undefined", file=file,
                                 field=f"{what}_um" + where, value=fit.amplitude_um)
    if not trap.snr > min_trap_snr:
        raise TraceFileError(f"the trap does not oscillate at {trap.frequency_hz:g} Hz (amplitude "
                             f"{trap.amplitude_um:.3g} +- {trap.amplitude_se_um:.3g} um); "
                             "check the frequency",
                             file=file, field="trap_um" + where, value=trap.amplitude_um)
    if bead.amplitude_um == 0.0:
        raise TraceFileError("the bead does not move at all; G is undefined", file=file,
                             field="bead_um" + where)
    if bead.snr < 3.0:
        warnings.warn(f"{key.label()}: bead amplitude {bead.amplitude_um:.3g} um is within 3 standard errors "
                      "of zero; G is unreliable", stacklevel=2)
    if bead.amplitude_um < 1e-6 * trap.amplitude_um:
        ratio = trap.amplitude_um / bead.amplitude_um
        raise TraceFileError(f"the bead moves {ratio:.3g} times less than the trap: G would be set by "
                             "round-off; is the bead stuck or the column wrong?",
                             file=file, field="bead_um" + where, value=bead.amplitude_um)
    c = kappa / (6.0 * math.pi * a)
    g = c * (trap.phasor / bead.phasor - 1.0)
    if g.real < 0 or g.imag < 0:
        warnings.warn(f"{key.label() or 'measurement'}: G' = {g.real * PA_PER_MPA:.3g} Pa, G'' = "
                      f"{g.imag * PA_PER_MPA:.3g} Pa: a negative modulus is not the response of a passive "
                      "medium (bead moving more than the trap, or leading it); check the traces",
                      stacklevel=2)
    se_re, se_im = _modulus_se(trap, bead, c)
    return MeasurementResult(key=key, trap=trap, bead=bead, trap_stiffness=kappa, bead_radius=a,
                             modulus_MPa=complex(g), storage_se_MPa=se_re, loss_se_MPa=se_im)


def analyse_traces(traces: Iterable[Trace], *, trap_stiffness: float, bead_radius: float, frequency: float,
                   drift_degree: int = 1, min_samples_per_period: float = 4.0,
                   file: Any = None) -> list[MeasurementResult]:
    """:func:`analyse_measurement` for every trace (e.g. from :func:`read_traces`).

    Args:
        traces: The measurements.
        trap_stiffness: kappa in uN/um (> 0).
        bead_radius: a in um (> 0).
        frequency: Oscillation frequency in Hz (> 0).
        drift_degree: Degree of the drift polynomial.
        min_samples_per_period: Minimum samples per period.
        file: File name for messages.

    Returns:
        One :class:`MeasurementResult` per trace, in order.
    """
    _number(trap_stiffness, "trap_stiffness", file=file, positive=True)
    _number(bead_radius, "bead_radius", file=file, positive=True)
    _number(frequency, "frequency", file=file, positive=True)
    _degree(drift_degree, file=file)
    return [analyse_measurement(tr.time_s, tr.trap_um, tr.bead_um, trap_stiffness=trap_stiffness,
                                bead_radius=bead_radius, frequency=frequency, drift_degree=drift_degree,
                                min_samples_per_period=min_samples_per_period, key=tr.key, file=file)
            for tr in traces]


# ---------------------------------------------------------------------- CSV files
def read_traces(path: str | os.PathLike) -> list[Trace]:
    """Read a trace CSV file (one or many measurements, tidy: one row per time sample).

    Required columns: ``time_s`` (s), ``trap_um``, ``bead_um`` (um). Optional: ``sample``,
    ``bead_id`` (labels), ``direction`` (``x`` or ``y``; y = stretch axis) and ``strain``
    (fraction). Rows with the same (sample, bead_id, direction, strain) form one measurement,
    sorted by time; rows may come in any order. Blank lines and lines starting with ``#``
    are ignored; extra columns are ignored.

    Args:
        path: The CSV file.

    Returns:
        The measurements in order of first appearance.

    Raises:
        TraceFileError: Missing file, missing column, non-numeric or non-finite value,
            unknown direction, a repeated time within a measurement, or no data rows.
    """
    p = Path(path)
    if not p.exists():
        raise TraceFileError("no such file", file=p)
    if p.is_dir():
        raise TraceFileError("is a folder, not a CSV file", file=p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise TraceFileError("not a text (UTF-8) CSV file", file=p) from None
    except OSError as exc:
        raise TraceFileError(f"cannot read it ({exc.strerror})", file=p) from None
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise TraceFileError("empty file (no header)", file=p)
    rows = list(csv.reader([line for _, line in lines]))
    header = [h.strip() for h in rows[0]]
    dup = [h for h in header if header.count(h) > 1]
    if dup:
        raise TraceFileError("column appears twice in the header", file=p, field=dup[0])
    for col in REQUIRED_COLUMNS:
        if col not in header:
            raise TraceFileError(f"missing column (found: {', '.join(header)})", file=p, field=col)
    if len(rows) < 2:
        raise TraceFileError("no data rows", file=p)
    idx = {h: i for i, h in enumerate(header)}
    groups: dict[MeasurementKey, list[tuple[float, float, float]]] = {}
    first_line: dict[MeasurementKey, int] = {}
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        if len(row) != len(header):
            raise TraceFileError(f"has {len(row)} values, the header has {len(header)} columns", file=p,
                                 field=f"line {lineno}", value=",".join(row))

        def num(col: str) -> float:
            raw = row[idx[col]].strip()
            if raw == "":
                raise TraceFileError("empty value", file=p, field=f"{col} (line {lineno})")
            try:
                v = float(raw)
            except ValueError:
                raise TraceFileError("not a number", file=p, field=f"{col} (line {lineno})",
                                     value=raw) from None
            if not math.isfinite(v):
                raise TraceFileError("not a finite number", file=p, field=f"{col} (line {lineno})", value=raw)
            return v

        t, xt, xb = num("time_s"), num("trap_um"), num("bead_um")
        direction = row[idx["direction"]].strip().lower() if "direction" in idx else ""
        if "direction" in idx and direction not in DIRECTIONS:
            raise TraceFileError(f"must be one of {', '.join(DIRECTIONS)} (y = stretch axis)", file=p,
                                 field=f"direction (line {lineno})", value=row[idx["direction"]])
        key = MeasurementKey(
            sample=row[idx["sample"]].strip() if "sample" in idx else "",
            bead_id=row[idx["bead_id"]].strip() if "bead_id" in idx else "",
            direction=direction,
            strain=num("strain") + 0.0 if "strain" in idx else 0.0,  # + 0.0 turns -0.0 into 0.0
        )
        groups.setdefault(key, []).append((t, xt, xb))
        first_line.setdefault(key, lineno)
    traces = []
    for key, data in groups.items():
        arr = np.array(data, dtype=float)
        order = np.argsort(arr[:, 0], kind="stable")
        arr = arr[order]
        rep = np.flatnonzero(np.diff(arr[:, 0]) == 0)
        if rep.size:
            raise TraceFileError(f"repeated time in measurement {key.label()} (a duplicated measurement?)",
                                 file=p, field="time_s", value=float(arr[rep[0], 0]))
        traces.append(Trace(key=key, time_s=arr[:, 0], trap_um=arr[:, 1], bead_um=arr[:, 2],
                            line=first_line[key]))
    return traces


def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return "nan" if math.isnan(value) else f"{float(value):.10g}"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return str(value)


def write_csv(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> Path:
    """Write a table (rows as mappings) to CSV, atomically; floats with 10 significant digits.

    Args:
        path: Output file.
        rows: The rows; each must have every column.
        columns: Column order.

    Returns:
        The path written.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([_fmt(row[c]) for c in columns])
    write_text(path, buf.getvalue())
    return Path(path)


def write_traces(path: str | os.PathLike, traces: Iterable[Trace]) -> Path:
    """Write measurements to a tidy trace CSV (the format :func:`read_traces` reads), atomically.

    Args:
        path: Output file.
        traces: The measurements.

    Returns:
        The path written.
    """
    rows = []
    for tr in traces:
        k = tr.key
        for t, xt, xb in zip(tr.time_s, tr.trap_um, tr.bead_um):
            rows.append({"sample": k.sample, "bead_id": k.bead_id, "direction": k.direction,
                         "strain": k.strain, "time_s": float(t), "trap_um": float(xt), "bead_um": float(xb)})
    return write_csv(path, rows, ("sample", "bead_id", "direction", "strain") + REQUIRED_COLUMNS)


# ---------------------------------------------------------------------- fold changes and summaries
def _row_of(item: MeasurementResult | Mapping[str, Any]) -> Mapping[str, Any]:
    return item.as_row() if isinstance(item, MeasurementResult) else item


def bead_table(measurements: Iterable[MeasurementResult | Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Fold changes against strain 0 and Y/X anisotropy, per sample, bead and strain.

    ``fold_change_d = G_d(strain) / G_d(0)`` for the same sample, bead and direction d;
    ``anisotropy_yx = fold_change_y / fold_change_x`` of the same bead. Missing data (no
    strain-0 measurement, a non-positive G at strain 0, a direction not measured) gives NaN,
    with one warning naming the first such bead.

    Args:
        measurements: :class:`MeasurementResult` objects, or mappings with ``sample``,
            ``bead_id``, ``direction``, ``strain`` and ``G_Pa`` (Pa).

    Returns:
        Rows with the columns :data:`BEAD_COLUMNS` (G in Pa), sorted by sample, bead, strain.

    Raises:
        TraceFileError: Two measurements with the same sample, bead, direction and strain,
            or a direction other than x and y.
    """
    g: dict[tuple[str, str, str, float], float] = {}
    for item in measurements:
        r = _row_of(item)
        k = (str(r["sample"]), str(r["bead_id"]), str(r["direction"]), float(r["strain"]) + 0.0)
        if k[2] not in DIRECTIONS:
            raise TraceFileError(f"must be one of {', '.join(DIRECTIONS)} for fold changes",
                                 field="direction", value=k[2])
        if k in g:
            raise TraceFileError(f"two measurements of sample {k[0]!r}, bead {k[1]!r}, {k[2]}, "
                                 f"strain {k[3]:g}", field="bead_id", value=k[1])
        g[k] = float(r["G_Pa"])
    beads = sorted({(s, b, e) for s, b, _, e in g})
    missing: list[str] = []
    out = []
    for s, b, e in beads:
        row: dict[str, Any] = {"sample": s, "bead_id": b, "strain": e}
        for d in DIRECTIONS:
            val = g.get((s, b, d, e), math.nan)
            ref = g.get((s, b, d, 0.0), math.nan)
            row[f"G_{d}_Pa"] = val
            row[f"G0_{d}_Pa"] = ref
            if not math.isnan(val) and not ref > 0:
                why = "no strain-0 measurement" if math.isnan(ref) else f"G at strain 0 = {ref:.3g} Pa"
                missing.append(f"sample {s!r} bead {b!r} {d} ({why})")
            row[f"fold_change_{d}"] = fold_change(val, ref)
        row["anisotropy_yx"] = anisotropy(row["fold_change_y"], row["fold_change_x"])
        out.append(row)
    if missing:
        uniq = list(dict.fromkeys(missing))
        warnings.warn(f"{len(uniq)} bead/direction series have no usable reference at strain 0, "
                      f"e.g. {uniq[0]}; their fold changes are NaN", stacklevel=2)
    return out


def summary_table(beads: Iterable[Mapping[str, Any]],
                  quantities: Sequence[str] = SUMMARY_QUANTITIES) -> list[dict[str, Any]]:
    """Mean +- standard error per strain: over the beads of each sample, over samples, and pooled.

    As in the paper's Fig. 1D-E: first the mean over the beads of a sample (``level = "sample"``),
    then the mean +- s.e. of these per-sample means over samples (``level = "samples"``).
    ``level = "beads"`` pools all beads of all samples.

    Args:
        beads: Rows of :func:`bead_table`.
        quantities: Columns to summarise (default G_x_Pa, G_y_Pa, fold changes, anisotropy).

    Returns:
        Rows with the columns :data:`SUMMARY_COLUMNS`, ordered by strain, quantity, level, sample.
    """
    rows = list(beads)
    strains = sorted({float(r["strain"]) for r in rows})
    samples = sorted({str(r["sample"]) for r in rows})
    out = []
    for e in strains:
        at = [r for r in rows if float(r["strain"]) == e]
        for q in quantities:
            per_sample = []
            for s in samples:
                vals = [float(r[q]) for r in at if str(r["sample"]) == s]
                if not vals:
                    continue
                m, se, n = mean_se(vals)
                out.append({"level": "sample", "sample": s, "strain": e, "quantity": q, "n": n, "mean": m,
                            "sem": se})
                if n:
                    per_sample.append(m)
            m, se, n = mean_se(per_sample)
            out.append({"level": "samples", "sample": "", "strain": e, "quantity": q, "n": n, "mean": m,
                        "sem": se})
            m, se, n = mean_se([float(r[q]) for r in at])
            out.append({"level": "beads", "sample": "", "strain": e, "quantity": q, "n": n, "mean": m,
                        "sem": se})
    return out


# ---------------------------------------------------------------------- plot
def plot_summary(summary: Iterable[Mapping[str, Any]], path: str | os.PathLike,
                 title: str | None = None) -> Path:
    """PNG of fold change (x and y) and Y/X anisotropy against strain (paper Fig. 1D-E), atomically.

    Points are the mean over samples of the per-sample bead means; error bars are the
    standard error over samples, or over beads where there is a single sample. Thin lines
    show the individual samples.

    Args:
        summary: Rows of :func:`summary_table`.
        path: Output PNG file.
        title: Optional figure title.

    Returns:
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = list(summary)

    def series(q: str, level: str, sample: str = "") -> tuple[np.ndarray, ...]:
        """Strain (%), mean, sem and n of one quantity at one level, sorted by strain."""
        sel = sorted((r for r in rows
                      if r["quantity"] == q and r["level"] == level and r["sample"] == sample),
                     key=lambda r: r["strain"])
        return (np.array([100.0 * r["strain"] for r in sel]), np.array([r["mean"] for r in sel], dtype=float),
                np.array([r["sem"] for r in sel], dtype=float), np.array([r["n"] for r in sel], dtype=int))

    fig = Figure(figsize=(9.0, 3.8))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    samples = sorted({r["sample"] for r in rows if r["level"] == "sample"})
    used = set()
    panels = ((ax1, (("fold_change_x", "x (perpendicular)", "tab:blue"),
                     ("fold_change_y", "y (stretch)", "tab:red"))),
              (ax2, (("anisotropy_yx", "Y/X", "tab:purple"),)))
    for ax, qs in panels:
        for q, label, colour in qs:
            e, m, se, n_samples = series(q, "samples")
            if e.size == 0:
                continue
            se_beads = series(q, "beads")[2]
            use_beads = n_samples < 2  # a single sample: error bars over its beads
            used.update({"beads"} if use_beads.any() else set())
            used.update({"samples"} if (~use_beads).any() else set())
            err = np.where(use_beads, se_beads, se)
            ax.errorbar(e, m, yerr=np.nan_to_num(err), color=colour, marker="o", capsize=3, label=label)
            if len(samples) > 1:
                for s in samples:
                    es, ms = series(q, "sample", s)[:2]
                    ax.plot(es, ms, color=colour, alpha=0.25, lw=0.8)
        ax.axhline(1.0, color="0.6", lw=0.8, ls="--")
        ax.set_xlabel("strain (%)")
        ax.legend(frameon=False)
    ax1.set_ylabel("stiffness fold change G / G(0)")
    ax2.set_ylabel("Y/X anisotropy")
    over = " and ".join(sorted(used)) if used else "samples"
    fig.suptitle((title + "\n" if title else "") + f"mean +- s.e. over {over}", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=130)
    return Path(path)


# ---------------------------------------------------------------------- one call
def run_microrheology(data: str | os.PathLike, out: str | os.PathLike, *, trap_stiffness: float,
                      bead_radius: float, frequency: float, drift_degree: int = 1,
                      min_samples_per_period: float = 4.0, plot: bool = True) -> dict[str, Any]:
    """Read a trace file, analyse every measurement and write the tables (and the plot).

    Writes into ``out`` (created if needed), all atomically: ``measurements.csv``
    (:data:`MEASUREMENT_COLUMNS`), ``beads.csv`` (:data:`BEAD_COLUMNS`), ``summary.csv``
    (:data:`SUMMARY_COLUMNS`), ``microrheology.json`` (parameters and counts) and, with
    ``plot``, ``microrheology.png``.

    Args:
        data: Trace CSV file (see :func:`read_traces`).
        out: Output folder.
        trap_stiffness: kappa in uN/um (> 0).
        bead_radius: a in um (> 0).
        frequency: Oscillation frequency in Hz (> 0).
        drift_degree: Degree of the drift polynomial (default 1).
        min_samples_per_period: Minimum samples per period (default 4).
        plot: Also write the PNG.

    Returns:
        ``{"measurements": [...], "beads": [...], "summary": [...], "files": {name: Path}}``.

    Raises:
        TraceFileError: Bad parameters or a bad file (nothing is written then).
    """
    kappa = _number(trap_stiffness, "trap_stiffness", positive=True)
    a = _number(bead_radius, "bead_radius", positive=True)
    f = _number(frequency, "frequency", positive=True)
    d = _degree(drift_degree)
    spp = _number(min_samples_per_period, "min_samples_per_period", minimum=2.0)
    traces = read_traces(data)
    results = analyse_traces(traces, trap_stiffness=kappa, bead_radius=a, frequency=f, drift_degree=d,
                             min_samples_per_period=spp, file=data)
    measurements = [r.as_row() for r in results]
    have_dirs = all(r.key.direction in DIRECTIONS for r in results)
    beads = bead_table(measurements) if have_dirs else []
    summary = summary_table(beads) if beads else []
    folder = ensure_dir(out, field="out")
    files = {"measurements": write_csv(folder / "measurements.csv", measurements, MEASUREMENT_COLUMNS)}
    if beads:
        files["beads"] = write_csv(folder / "beads.csv", beads, BEAD_COLUMNS)
        files["summary"] = write_csv(folder / "summary.csv", summary, SUMMARY_COLUMNS)
        if plot:
            files["plot"] = plot_summary(summary, folder / "microrheology.png", title=Path(data).name)
    info = {"data": str(data), "trap_stiffness_uN_per_um": kappa, "bead_radius_um": a, "frequency_hz": f,
            "drift_degree": d, "min_samples_per_period": spp,
            "G_scale_Pa": kappa / (6.0 * math.pi * a) * PA_PER_MPA,
            "measurements": len(results), "beads": len({(r.key.sample, r.key.bead_id) for r in results}),
            "samples": len({r.key.sample for r in results}),
            "strains": sorted({r.key.strain for r in results}),
            "dphi_convention": "dphi = phi_trap - phi_bead = arg(X_trap / X_bead); > 0 when the bead lags",
            "files": sorted(str(p.name) for p in files.values())}
    files["info"] = folder / "microrheology.json"
    write_text(files["info"], json.dumps(info, indent=2) + "\n")
    return {"measurements": measurements, "beads": beads, "summary": summary, "files": files}
