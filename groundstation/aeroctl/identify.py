"""Identification from a free vibration: natural frequencies, viscous damping, Coulomb friction.

This is what Block & Gilliatt (AIAA 97-0016) did by hand on the rig: release the wing from a
displacement at zero wind, record the decay, read the frequency off the zero crossings, the
viscous damping off the logarithmic decrement, and the Coulomb friction off the linear
amplitude decay (a single-degree-of-freedom oscillator m x'' + k x + F sign(x') = 0 loses
ΔA = 4 F / k of amplitude per cycle, at the undamped frequency).

Two kinds of record are handled:

* **one axis free** (the other restrained, or too small to matter: its potential energy
  k A² below 1 % of the other's). The extrema of the free axis give an amplitude sequence
  a_j = |e_{j+1} - e_j| / 2 (half the peak-to-peak of each half cycle, so an offset of the rest
  position, which friction causes, cancels). Three envelopes are fitted by least squares in
  amplitude units:

  - exponential ``a0 exp(-σ t)`` (viscous): log decrement δ = σ T_d, ζ = δ / sqrt(4π² + δ²),
    and with the model stiffness k and ω_n² = σ² + ω_d²: m = k / ω_n², c = 2 σ m;
  - linear ``a0 - r t`` (Coulomb): ΔA per cycle = r T, F = k ΔA / 4;
  - both ``a' = -σ a - r`` (reported, and used with ``damping_model="mixed"``).

  The better of exponential and linear (smaller RMS residual) is the verdict.

* **both axes free**: the two coupled modes are fitted jointly to both channels by variable
  projection (per channel an offset plus Σ_i env_i(t) (A cos ω_i t + B sin ω_i t), the modal
  frequencies and decay rates shared), once with exponential and once with linear envelopes.
  The modal damping ratios are mapped to c_h, c_α through the model's zero-wind mass and
  stiffness (including the aerodynamic added mass). Friction magnitudes are not separable per
  axis from a coupled record: restrain one axis to identify them.

The stiffnesses always come from the model file (``k_h``, ``k_α``), as in the paper.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import optimize, signal

from .errors import UserError
from .model import RigModel, state_space

AXES = ("plunge", "pitch")
RESTRAINED_ENERGY_RATIO = 0.01
MIN_HALF_CYCLES = 4
DAMPING_MODELS = ("auto", "viscous", "coulomb", "mixed")


# ----------------------------------------------------------------------------------------- input
@dataclass
class Record:
    """A free-vibration record: time [s], plunge [m], pitch [rad], and where it came from."""

    t: np.ndarray
    h: np.ndarray
    alpha: np.ndarray
    source: str
    columns: str = ""


def _check_record(rec: Record) -> Record:
    n = len(rec.t)
    if n < 16:
        raise UserError(f"{rec.source}: only {n} samples, need a free decay of several cycles")
    for name, x in (("t_s", rec.t), ("h_m", rec.h), ("alpha_rad", rec.alpha)):
        if not np.all(np.isfinite(x)):
            raise UserError(f"{rec.source}: column {name} has non-finite values")
    dt = np.diff(rec.t)
    if np.any(dt <= 0):
        raise UserError(f"{rec.source}: t_s is not strictly increasing")
    if np.max(dt) > 1.5 * np.median(dt):
        raise UserError(f"{rec.source}: t_s is not uniformly sampled (gap of {np.max(dt):.6g} s)")
    return rec


def load_record(path: str | Path, use_truth: bool = False) -> Record:
    """Read a run file (as written by the runner), a run folder recorded by ``aeroctl log``
    (its LCM log, else its rrd) or a CSV with ``t_s,h_m,alpha_rad`` columns.

    From a run file the encoder-derived measurements ``y_h_m``, ``y_alpha_rad`` are used (what
    the rig gives), or the simulator's true ``h_m``, ``alpha_rad`` with ``use_truth``.

    Parameters
    ----------
    path : str or Path
        The run file or folder, or the CSV.
    use_truth : bool
        Take the simulator's true state instead of the measurements (run files only).

    Returns
    -------
    Record
        Time [s], plunge [m] and pitch [rad], and where they came from.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such file")
    if p.is_dir() and not (p / "run.bin").exists() and ((p / "lcm.log").exists() or (p / "telemetry.rrd").exists()):
        # a run folder recorded on the rig by `aeroctl log`: the firmware's encoder values
        from .ops.runlog import load_recorded_run

        if use_truth:
            raise UserError(f"{p}: a recorded run has no true state (--truth is for simulated runs)")
        run = load_recorded_run(p)
        rec = Record(
            np.asarray(run["t_s"], float),
            np.asarray(run["h_m"], float),
            np.asarray(run["alpha_rad"], float),
            str(run.meta.get("source") or p),
            "y_h_m,y_alpha_rad",
        )
        return _check_record(rec)
    if p.is_dir() or p.suffix != ".csv":
        from .runfile import read_run

        run = read_run(p)
        names = ("h_m", "alpha_rad") if use_truth else ("y_h_m", "y_alpha_rad")
        if not all(run.has(n) for n in names):
            names = ("h_m", "alpha_rad")
        for n in ("t_s",) + names:
            if not run.has(n):
                raise UserError(f"run file {run.path}: no column {n!r}")
        rec = Record(
            np.asarray(run["t_s"], float),
            np.asarray(run[names[0]], float),
            np.asarray(run[names[1]], float),
            str(run.path),
            ",".join(names),
        )
        return _check_record(rec)
    from .fileio import read_text_file

    try:
        rows = list(csv.reader(read_text_file(p, "CSV file", 256 << 20).splitlines()))
    except csv.Error as exc:
        raise UserError(f"{p}: not a CSV file: {exc}") from None
    if not rows:
        raise UserError(f"{p}: empty CSV")
    header = [c.strip() for c in rows[0]]
    idx = {}
    for n in ("t_s", "h_m", "alpha_rad"):
        if n not in header:
            raise UserError(f"{p}: CSV has no column {n!r} (need t_s,h_m,alpha_rad)")
        idx[n] = header.index(n)
    data = {n: [] for n in idx}
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            for n, i in idx.items():
                data[n].append(float(row[i]))
        except (ValueError, IndexError):
            raise UserError(f"{p}: line {line}: not a number in t_s,h_m,alpha_rad") from None
    rec = Record(np.array(data["t_s"]), np.array(data["h_m"]), np.array(data["alpha_rad"]), str(p), "h_m,alpha_rad")
    return _check_record(rec)


# -------------------------------------------------------------------------------- single axis
@dataclass
class EnvelopeFit:
    """One envelope model fitted to the amplitude sequence."""

    model: str  # "exponential", "linear" or "mixed"
    a0: float  # amplitude at the first extremum pair [m or rad]
    sigma_1_s: float  # exponential decay rate σ [1/s] (0 for linear)
    rate_per_s: float  # linear amplitude loss r [m/s or rad/s] (0 for exponential)
    rms: float  # RMS residual [m or rad]

    def predict(self, t):
        t = np.asarray(t, float)
        return _envelope_mixed(t, self.a0, self.sigma_1_s, self.rate_per_s)


def _envelope_mixed(t, a0, sigma, r):
    # a' = -σ a - r  =>  a = a0 e^{-σt} - r (1 - e^{-σt}) / σ  (→ a0 - r t as σ → 0)
    if sigma * max(float(np.max(t)), 1e-12) < 1e-9:
        return a0 - r * t
    return a0 * np.exp(-sigma * t) + r * np.expm1(-sigma * t) / sigma


def fit_envelopes(t: np.ndarray, a: np.ndarray) -> dict[str, EnvelopeFit]:
    """Least-squares fits of the exponential, linear and mixed envelopes (t from the first).

    Parameters
    ----------
    t : numpy.ndarray
        Times of the half-cycle amplitudes [s].
    a : numpy.ndarray
        The amplitudes [m or rad].

    Returns
    -------
    dict of str to EnvelopeFit
        ``"exponential"`` (viscous), ``"linear"`` (Coulomb) and ``"mixed"`` (both) fits.
    """
    t = np.asarray(t, float) - t[0]
    a = np.asarray(a, float)
    out = {}
    # Linear: ordinary least squares.
    X = np.column_stack([np.ones_like(t), -t])
    (a0, r), *_ = np.linalg.lstsq(X, a, rcond=None)
    out["linear"] = EnvelopeFit("linear", float(a0), 0.0, float(r), float(np.sqrt(np.mean((a - (a0 - r * t)) ** 2))))
    # Exponential: start from the log-linear fit, then fit in amplitude units.
    pos = a > 0
    c1, c0 = np.polyfit(t[pos], np.log(a[pos]), 1)
    res = optimize.least_squares(
        lambda p: p[0] * np.exp(-p[1] * t) - a, [math.exp(c0), max(-c1, 0.0)], bounds=([0, 0], [np.inf, np.inf])
    )
    a0e, se = res.x
    out["exponential"] = EnvelopeFit("exponential", float(a0e), float(se), 0.0, float(np.sqrt(np.mean(res.fun**2))))
    # Mixed: both mechanisms; start from each pure fit and keep the better optimum.
    best = None
    for p0 in ([a0e, se, 0.0], [a0, 1e-6, max(r, 0.0)], [a0, 0.5 * se, 0.5 * max(r, 0.0)]):
        rm = optimize.least_squares(
            lambda p: _envelope_mixed(t, *p) - a, p0, bounds=([0, 0, 0], [np.inf, np.inf, np.inf])
        )
        if best is None or rm.cost < best.cost:
            best = rm
    out["mixed"] = EnvelopeFit(
        "mixed", float(best.x[0]), float(best.x[1]), float(best.x[2]), float(np.sqrt(np.mean(best.fun**2)))
    )
    return out


def dominant_frequency_hz(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency of the largest spectral peak (Hann window, zero padding, parabolic peak).

    Parameters
    ----------
    t : numpy.ndarray
        Time [s], evenly spaced.
    x : numpy.ndarray
        The signal.

    Returns
    -------
    float
        The peak's frequency [Hz], interpolated between bins.
    """
    dt = float(np.median(np.diff(t)))
    y = (x - np.mean(x)) * np.hanning(len(x))
    nfft = 1 << int(math.ceil(math.log2(len(x) * 8)))
    S = np.abs(np.fft.rfft(y, nfft))
    S[0] = 0.0
    k = int(np.argmax(S))
    if 0 < k < len(S) - 1:
        y0, y1, y2 = np.log(S[k - 1 : k + 2] + 1e-300)
        den = y0 - 2 * y1 + y2
        k = k + (0.5 * (y0 - y2) / den if den != 0 else 0.0)
    return float(k / (nfft * dt))


def half_cycle_amplitudes(t, x, res, min_amp_counts):
    """Alternating extrema of a free decay and the half-cycle amplitudes between them.

    Parameters
    ----------
    t : numpy.ndarray
        Time [s].
    x : numpy.ndarray
        One axis's displacement [m or rad].
    res : float
        Its encoder resolution [m or rad per count].
    min_amp_counts : float
        The amplitude sequence is cut at the first amplitude below this many counts (after that
        the record is noise, quantisation or stuck).

    Returns
    -------
    t_ext, x_ext : numpy.ndarray
        Times and values of the extrema above the threshold.
    t_amp, amp : numpy.ndarray
        The amplitudes a_j = |x_{j+1} - x_j| / 2 and their midpoint times.
    """
    dt = float(np.median(np.diff(t)))
    # Only the part still moving: drop the tail once the signal stays within the threshold
    # of its final value (stuck by stiction, or decayed into quantisation/noise).
    tail = np.median(x[-max(1, len(x) // 20) :])
    dev = np.abs(x - tail) >= min_amp_counts * res
    n_act = int(np.nonzero(dev)[0][-1]) + 1 if np.any(dev) else 0
    if n_act < 16:
        raise UserError("no oscillation above the threshold in the record")
    f = dominant_frequency_hz(t[:n_act], x[:n_act])
    if not f > 0:
        raise UserError("no oscillation found in the record")
    dist = max(1, int(0.6 / f / dt))
    prom = 2.0 * res
    imax, _ = signal.find_peaks(x, distance=dist, prominence=prom)
    imin, _ = signal.find_peaks(-x, distance=dist, prominence=prom)
    ext = sorted([(i, 1) for i in imax] + [(i, -1) for i in imin])
    # The release itself is the first extremum (find_peaks never reports an end point).
    if ext and ext[0][0] > 0:
        s0 = 1 if x[0] > x[ext[0][0]] else -1
        if s0 != ext[0][1] and abs(x[0] - x[ext[0][0]]) > prom:
            ext.insert(0, (0, s0))
    merged = []
    for i, s in ext:  # enforce alternation: of two same-type neighbours keep the more extreme
        if merged and merged[-1][1] == s:
            if s * x[i] > s * x[merged[-1][0]]:
                merged[-1] = (i, s)
        else:
            merged.append((i, s))
    idx = np.array([i for i, _ in merged], dtype=int)
    if len(idx) < 2:
        return idx, np.array([]), np.array([]), np.array([])
    xe, te = x[idx], t[idx]
    amp = np.abs(np.diff(xe)) / 2
    tm = 0.5 * (te[1:] + te[:-1])
    below = np.nonzero(amp < min_amp_counts * res)[0]
    n = int(below[0]) if len(below) else len(amp)
    return te[: n + 1], xe[: n + 1], tm[:n], amp[:n]


@dataclass
class AxisResult:
    """Identification of one freely vibrating axis."""

    axis: str
    stiffness: float  # from the model file [N/m or N m/rad]
    resolution: float  # encoder resolution [m or rad]
    freq_hz: float  # damped (= undamped for pure Coulomb) frequency from extrema
    n_half_cycles: int
    log_decrement: float  # δ per cycle, from the exponential fit
    zeta: float  # viscous damping ratio from δ
    viscous: float  # c [kg/s or kg m²/s] from the exponential fit
    coulomb: float  # F [N or N m] from the linear fit
    amp_loss_per_cycle: float  # ΔA of the linear fit [m or rad]
    mixed_viscous: float  # c and F of the mixed fit
    mixed_coulomb: float
    fits: dict
    better: str  # "viscous" or "coulomb"
    t_amp: np.ndarray = field(repr=False, default=None)
    amp: np.ndarray = field(repr=False, default=None)

    def to_json(self) -> dict:
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in ("fits", "t_amp", "amp")}
        d["fits"] = {k: dataclasses.asdict(v) for k, v in self.fits.items()}
        d["residual_ratio_linear_over_exponential"] = (
            self.fits["linear"].rms / self.fits["exponential"].rms if self.fits["exponential"].rms > 0 else None
        )
        return d


def identify_axis(axis: str, t, x, k: float, res: float, min_amp_counts: float = 10.0) -> AxisResult:
    """Frequency, log-decrement damping and Coulomb friction of one free single-axis decay.

    Parameters
    ----------
    axis : str
        ``"plunge"`` or ``"pitch"`` (named in the result and errors).
    t : numpy.ndarray
        Time [s] from the release.
    x : numpy.ndarray
        The axis's displacement [m or rad].
    k : float
        The axis's stiffness from the model file [N/m or N m/rad].
    res : float
        Its encoder resolution [m or rad].
    min_amp_counts : float
        Amplitudes below this many counts are not used.

    Returns
    -------
    AxisResult
        Frequency, log decrement and damping ratio, viscous coefficient, Coulomb friction, the
        mixed fit and which model fits better; a :class:`UserError` with too few half cycles.
    """
    te, xe, tm, amp = half_cycle_amplitudes(t, x, res, min_amp_counts)
    if len(amp) < MIN_HALF_CYCLES:
        raise UserError(
            f"{axis}: only {len(amp)} half cycles above {min_amp_counts:g} encoder "
            f"counts, need {MIN_HALF_CYCLES} (record too short or too small?)"
        )
    # Period from the extremum times: t_j = t0 + j T/2 (least squares).
    half_T = float(np.polyfit(np.arange(len(te)), te, 1)[0])
    T = 2 * half_T
    wd = 2 * math.pi / T
    fits = fit_envelopes(tm, amp)
    ex, li, mx = fits["exponential"], fits["linear"], fits["mixed"]
    sigma = ex.sigma_1_s
    delta = sigma * T
    zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    wn2 = sigma**2 + wd**2
    c = 2 * sigma * k / wn2
    dA = li.rate_per_s * T
    F = k * dA / 4
    # Mixed: a' = -σ a - r; the Coulomb part is r = 4 F / (k T_n), the viscous part c = 2 σ m.
    wn2m = mx.sigma_1_s**2 + wd**2
    better = "viscous" if ex.rms <= li.rms else "coulomb"
    return AxisResult(
        axis,
        k,
        res,
        1.0 / T,
        len(amp),
        delta,
        zeta,
        c,
        max(F, 0.0),
        dA,
        2 * mx.sigma_1_s * k / wn2m,
        k * mx.rate_per_s * T / 4,
        fits,
        better,
        tm,
        amp,
    )


# ------------------------------------------------------------------------------------ coupled
def _structural_subsystem(rig: RigModel, c_h: float, c_alpha: float) -> np.ndarray:
    """The 4x4 (h, α, h', α') block of A at zero wind (β held at 0 by the servo: the β row of
    the model does not depend on h, α, so this block carries the structural eigenvalues)."""
    A, *_ = state_space(dataclasses.replace(rig, c_h=c_h, c_alpha=c_alpha), 0.0)
    i = [0, 1, 3, 4]
    return A[np.ix_(i, i)]


def modal_parameters(rig: RigModel, c_h: float, c_alpha: float):
    """(frequencies [Hz], damping ratios) of the two zero-wind modes, ascending frequency.

    Parameters
    ----------
    rig : RigModel
        The rig model (mass, stiffness).
    c_h, c_alpha : float
        Plunge and pitch viscous damping [kg/s, kg m^2/s].

    Returns
    -------
    freqs : numpy.ndarray
        The two modal frequencies [Hz].
    zetas : numpy.ndarray
        Their damping ratios.
    """
    lam = np.linalg.eigvals(_structural_subsystem(rig, c_h, c_alpha))
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    return np.abs(lam) / (2 * math.pi), -lam.real / np.abs(lam)


def _varpro(theta, t, Y, env):
    """Residual of the two-mode model for nonlinear parameters theta = (ω1, s1, ω2, s2);
    per channel the linear coefficients (offset, A_i, B_i) are solved by least squares."""
    cols = [np.ones_like(t)]
    for i in range(2):
        w, s = theta[2 * i], theta[2 * i + 1]
        e = np.exp(-s * t) if env == "exponential" else np.clip(1.0 - s * t, 0.0, None)
        cols += [e * np.cos(w * t), e * np.sin(w * t)]
    X = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    return (X @ coef - Y).ravel(), coef


@dataclass
class CoupledResult:
    """Identification of a record with both axes free (two coupled modes)."""

    freqs_hz: list
    zetas: list
    c_h: float
    c_alpha: float
    model_freqs_hz: list  # the model's zero-wind frequencies with the identified damping
    rms_exponential: float  # RMS residual of the joint fit, in encoder counts
    rms_linear: float
    better: str

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def identify_coupled(t, h, alpha, rig: RigModel, min_amp_counts: float = 10.0) -> CoupledResult:
    """Two-mode fit of a free decay with both axes moving; modal ζ mapped to c_h, c_α.

    Parameters
    ----------
    t : numpy.ndarray
        Time [s] from the release.
    h, alpha : numpy.ndarray
        Plunge [m] and pitch [rad].
    rig : RigModel
        The rig model (mass, stiffness, encoder resolutions).
    min_amp_counts : float
        The record is cut once its envelope stays below this many counts.

    Returns
    -------
    CoupledResult
        The modal frequencies and damping ratios, the damping coefficients that give them, and
        the residuals of the exponential and linear fits.
    """
    res = np.array([rig.plunge_m_per_count, rig.pitch_rad_per_count])
    Y = np.column_stack([h / res[0], alpha / res[1]])  # in counts: both channels comparable
    # Keep the part of the record that is still moving (envelope above the threshold).
    mag = np.max(np.abs(Y - np.median(Y[-max(1, len(Y) // 10) :], axis=0)), axis=1)
    f0 = min(modal_parameters(rig, rig.c_h, rig.c_alpha)[0])
    win = max(1, int(1.0 / f0 / np.median(np.diff(t))))
    env = np.maximum.accumulate(mag[::-1])[::-1]  # largest value from here to the end
    keep = env >= min_amp_counts
    n = int(np.nonzero(keep)[0][-1]) + 1 if np.any(keep) else 0
    n = min(len(t), n + win)
    step = max(1, int(round(0.004 / np.median(np.diff(t)))))  # ~250 Hz is plenty for 2.5 Hz
    tt, YY = t[:n:step] - t[0], Y[:n:step]
    if tt.size < 50 or tt[-1] < 3.0 / f0:
        raise UserError(
            f"coupled record: only {tt[-1] if tt.size else 0:.2f} s of motion above "
            f"{min_amp_counts:g} counts, need at least 3 periods of the slow mode"
        )
    # Initial frequencies: the model's, refined by the spectra of both channels.
    fm, zm = modal_parameters(rig, rig.c_h, rig.c_alpha)
    best = {}
    for envname in ("exponential", "linear"):
        fits = []
        for scale in (1.0, 0.3, 3.0):
            s0 = [scale * zm[i] * 2 * math.pi * fm[i] for i in range(2)]
            if envname == "linear":
                s0 = [1.0 / (tt[-1] * 1.5 / scale) for _ in range(2)]
            x0 = [2 * math.pi * fm[0], max(s0[0], 1e-4), 2 * math.pi * fm[1], max(s0[1], 1e-4)]
            r = optimize.least_squares(
                lambda th: _varpro(th, tt, YY, envname)[0], x0, bounds=([0.1, 0, 0.1, 0], [np.inf] * 4), x_scale="jac"
            )
            fits.append(r)
        best[envname] = min(fits, key=lambda r: r.cost)
    bx = best["exponential"].x
    order = np.argsort([bx[0], bx[2]])
    w = np.array([bx[0], bx[2]])[order]
    s = np.array([bx[1], bx[3]])[order]
    wn = np.sqrt(w**2 + s**2)
    zeta = s / wn
    fr = wn / (2 * math.pi)

    def resid(c):
        _, zz = modal_parameters(rig, c[0], c[1])
        return zz - zeta

    sol = optimize.least_squares(
        resid,
        [max(rig.c_h, 1e-3), max(rig.c_alpha, 1e-5)],
        bounds=([0, 0], [np.inf, np.inf]),
        x_scale=[max(rig.c_h, 1.0), max(rig.c_alpha, 0.01)],
    )
    mf, _ = modal_parameters(rig, *sol.x)
    rms = {k: float(np.sqrt(np.mean(v.fun**2))) for k, v in best.items()}
    return CoupledResult(
        [float(x) for x in fr],
        [float(x) for x in zeta],
        float(sol.x[0]),
        float(sol.x[1]),
        [float(x) for x in mf],
        rms["exponential"],
        rms["linear"],
        "viscous" if rms["exponential"] <= rms["linear"] else "coulomb",
    )


# --------------------------------------------------------------------------------------- driver
@dataclass
class Identification:
    """Result of :func:`identify`: which axes moved and what was found."""

    kind: str  # "plunge", "pitch" (one axis free) or "coupled"
    damping_model: str  # the model written to the fragment
    axes: dict  # axis name -> AxisResult (one-axis records)
    coupled: CoupledResult | None
    source: str = ""
    energy_ratio: float = 0.0  # restrained/free potential energy (one-axis records)

    def estimates(self) -> dict:
        """Model-file keys -> values that the record determines (under ``damping_model``)."""
        out = {}
        if self.coupled is not None:
            out["structure.plunge_damping_kg_per_s"] = self.coupled.c_h
            out["structure.pitch_damping_kg_m2_per_s"] = self.coupled.c_alpha
            return out
        for name, r in self.axes.items():
            dkey = "structure.plunge_damping_kg_per_s" if name == "plunge" else "structure.pitch_damping_kg_m2_per_s"
            fkey = "friction.plunge_coulomb_n" if name == "plunge" else "friction.pitch_coulomb_nm"
            if self.damping_model == "viscous":
                out[dkey], out[fkey] = r.viscous, 0.0
            elif self.damping_model == "coulomb":
                out[dkey], out[fkey] = 0.0, r.coulomb
            else:
                out[dkey], out[fkey] = r.mixed_viscous, r.mixed_coulomb
        return out

    def to_json(self) -> dict:
        d = {
            "source": self.source,
            "kind": self.kind,
            "damping_model": self.damping_model,
            "estimates": self.estimates(),
            "axes": {k: v.to_json() for k, v in self.axes.items()},
            "coupled": self.coupled.to_json() if self.coupled else None,
        }
        if self.kind != "coupled":
            d["restrained_energy_ratio"] = self.energy_ratio
        return d

    def fragment(self) -> str:
        """The estimates as a TOML fragment in the rig model file's format."""
        est = self.estimates()
        lines = [
            f"# aeroctl identify: free-decay estimates from {self.source or 'a record'}",
            f"# record: {self.kind}; damping model: {self.damping_model}",
        ]
        if self.kind == "coupled":
            lines.append("# friction is not separable per axis from a coupled record: restrain one axis to identify it")
        elif len(self.axes) == 1:
            other = "pitch" if self.kind == "plunge" else "plunge"
            lines.append(f"# the {other} axis was restrained: its keys are not determined here")
        for section in ("structure", "friction"):
            keys = [k for k in est if k.startswith(section + ".")]
            if keys:
                lines += ["", f"[{section}]"]
                lines += [f"{k.split('.', 1)[1]} = {est[k]:.6g}" for k in keys]
        return "\n".join(lines) + "\n"


def identify(
    rec: Record, rig: RigModel, damping_model: str = "auto", min_amp_counts: float = 10.0, start_s: float | None = None
) -> Identification:
    """Identify frequencies, damping and friction from a free-vibration record.

    Parameters
    ----------
    rec : Record
        The decay, released at or before ``start_s`` (default: the largest displacement).
    rig : RigModel
        Supplies the stiffnesses k_h, k_α and the encoder resolutions.
    damping_model : {"auto", "viscous", "coulomb", "mixed"}
        What to write: "auto" takes the better of the exponential and linear envelope fits.
    min_amp_counts : float
        Half-cycle amplitudes below this many encoder counts are not used.
    start_s : float or None
        The release time [s] (None: the sample of largest potential energy).

    Returns
    -------
    Identification
        Whether one axis or both moved, each axis's (or the coupled) result, and the model
        file values they give (:meth:`Identification.estimates`).
    """
    if damping_model not in DAMPING_MODELS:
        raise UserError(f"damping model must be one of {', '.join(DAMPING_MODELS)}")
    if not (min_amp_counts > 0 and math.isfinite(min_amp_counts)):
        raise UserError("--min-amplitude must be a positive number of counts")
    t, h, al = rec.t, rec.h, rec.alpha
    k = {"plunge": rig.k_h, "pitch": rig.k_alpha}
    res = {"plunge": rig.plunge_m_per_count, "pitch": rig.pitch_rad_per_count}
    x = {"plunge": h, "pitch": al}
    # Start at the release: the largest displacement (in potential energy) of the record.
    energy = (
        rig.k_h * (h - np.median(h[-len(h) // 10 :])) ** 2 + rig.k_alpha * (al - np.median(al[-len(al) // 10 :])) ** 2
    )
    i0 = int(np.argmax(energy)) if start_s is None else int(np.searchsorted(t, start_s))
    if i0 >= len(t) - 16:
        raise UserError(f"{rec.source}: nothing left of the record after the release")
    t, x = t[i0:], {a: v[i0:] for a, v in x.items()}
    pe = {a: k[a] * (0.5 * np.ptp(x[a])) ** 2 for a in AXES}
    for a in AXES:
        if np.ptp(x[a]) < 2 * min_amp_counts * res[a]:
            pe[a] = 0.0
    if max(pe.values()) == 0.0:
        raise UserError(f"{rec.source}: no motion above {min_amp_counts:g} encoder counts in either axis")
    free = [a for a in AXES if pe[a] >= RESTRAINED_ENERGY_RATIO * max(pe.values())]
    if len(free) == 1:
        a = free[0]
        other = "pitch" if a == "plunge" else "plunge"
        r = identify_axis(a, t, x[a], k[a], res[a], min_amp_counts)
        model = r.better if damping_model == "auto" else damping_model
        return Identification(a, model, {a: r}, None, rec.source, pe[other] / pe[a])
    if damping_model not in ("auto", "viscous"):
        raise UserError(
            f"damping model {damping_model!r} needs a single-axis record (both axes move here; restrain one)"
        )
    c = identify_coupled(t, x["plunge"], x["pitch"], rig, min_amp_counts)
    return Identification("coupled", "viscous", {}, c, rec.source)


def write_fragment(text: str, path: str | Path, force: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file + rename); refuse to overwrite.

    Parameters
    ----------
    text : str
        The model-file fragment.
    path : str or Path
        Where to write it (its folder must exist).
    force : bool
        Replace an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    p = Path(path)
    if p.exists() and not force:
        raise UserError(f"{p} exists (use --force to overwrite)")
    if p.is_dir():
        raise UserError(f"{p} is a folder")
    d = p.parent if str(p.parent) else Path(".")
    if not d.is_dir():
        raise UserError(f"{p}: folder {d} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=d)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, p)
    except OSError as exc:
        raise UserError(f"{p}: cannot write: {exc.strerror}") from None
    return p
