"""Closed-loop analysis of a gain set: eigenvalues over airspeed, stable interval, damping, plot.

The plant is the design model at the sweep airspeed U, discretised (zero-order hold) at the gain
set's tick; the controller is the entry whose interval covers U (a single-entry set: that entry
at every U). With the observer in the loop the 2n-state discrete system is::

    [x ]+   [ Phi(U)        -Gamma(U) K             ] [x ]
    [x^]  = [ L C    Phi_c - Gamma_c K - L C        ] [x^]

(``Phi_c, Gamma_c`` the controller's own model, from its design airspeed); full-state feedback
is ``Phi(U) - Gamma(U) K``. A loop is stable when its spectral radius is below 1. Interval ends
are found by root bracketing of ``radius(U) - 1`` (Brent), not read off the grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from .errors import UserError
from .model import RigModel, state_space

SEARCH_FLOOR_MPS = 0.2  # the loop radius tends to 1 as U -> 0 (lag poles -> integrators)
SEARCH_CEIL_MPS = 60.0


def discretize_zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Zero-order-hold discretisation: exp([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]].

    Parameters
    ----------
    A : numpy.ndarray
        Continuous state matrix, n x n.
    B : numpy.ndarray
        Continuous input matrix, n x m.
    dt : float
        Sample period [s] (the firmware tick, 1 / tick_hz).

    Returns
    -------
    Phi : numpy.ndarray
        Discrete state matrix, n x n.
    Gamma : numpy.ndarray
        Discrete input matrix, n x m (the input held constant over the period).
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def plant_discrete(rig: RigModel, U: float, tick_hz: float, n_states: int = 12):
    """(Phi, Gamma, C) of the rig at airspeed U, ZOH at the tick.

    Parameters
    ----------
    rig : RigModel
        The rig model.
    U : float
        Airspeed [m/s].
    tick_hz : float
        Controller tick the plant is sampled at [Hz].
    n_states : int
        12 (Jones aerodynamic lags, the state contract) or 8 (quasi-steady).

    Returns
    -------
    Phi, Gamma : numpy.ndarray
        Discrete state (n x n) and flap-command input (n x 1) matrices.
    C : numpy.ndarray
        Measurement matrix (2 x n: plunge and pitch, the encoders).
    """
    A, B, C, _ = state_space(rig, U, n_states)
    Phi, Gamma = discretize_zoh(A, B, 1.0 / tick_hz)
    return Phi, Gamma, C


def observer_loop_matrix(Phi_p, Gamma_p, C_p, ctrl: dict) -> np.ndarray:
    """2n x 2n closed loop of plant (Phi_p, Gamma_p, C_p) with an observer-based controller.

    The plant state and the observer's estimate advance together, z = [x, x^], with the command
    u = -K x^ applied every tick (no frame hold: :func:`frame_hold_loop_matrix` has it).

    Parameters
    ----------
    Phi_p, Gamma_p, C_p : numpy.ndarray
        The discrete plant (:func:`plant_discrete`), n states.
    ctrl : dict
        The controller's numpy arrays Phi (n x n), Gamma (n x 1), L (n x 2), C (2 x n), K (1 x n)
        (:func:`entry_arrays`).

    Returns
    -------
    numpy.ndarray
        The 2n x 2n one-tick matrix; the loop is stable when its spectral radius is below 1.
    """
    n = Phi_p.shape[0]
    K = ctrl["K"].reshape(1, n)
    Gc = ctrl["Gamma"].reshape(n, 1)
    top = np.hstack([Phi_p, -Gamma_p @ K])
    bot = np.hstack([ctrl["L"] @ C_p, ctrl["Phi"] - Gc @ K - ctrl["L"] @ ctrl["C"]])
    return np.vstack([top, bot])


def full_state_matrix(Phi_p, Gamma_p, K) -> np.ndarray:
    """One tick of the plant under full-state feedback u = -K x: Phi - Gamma K.

    The reference the observer loop is compared with (what the regulator alone would do if
    every state were measured).

    Parameters
    ----------
    Phi_p, Gamma_p : numpy.ndarray
        The discrete plant, n states (:func:`plant_discrete`).
    K : array_like
        The regulator gain, n numbers (any shape that reshapes to 1 x n).

    Returns
    -------
    numpy.ndarray
        The n x n closed-loop matrix.
    """
    n = Phi_p.shape[0]
    return Phi_p - Gamma_p @ np.asarray(K).reshape(1, n)


def frame_ratio(rig: RigModel, tick_hz: float) -> int:
    """Controller ticks per servo PWM frame (20 for a 1 kHz tick and 50 Hz frames).

    The plant latches the pulse at each frame edge, so the servo sees every ``ratio``-th command
    of the firmware and holds it for a frame. A rate that is not a whole number of ticks per
    frame is refused (the edges would drift through the ticks; the lifted model below needs a
    period).

    Parameters
    ----------
    rig : RigModel
        The rig model (its ``pwm_frame_hz``).
    tick_hz : float
        Controller tick [Hz].

    Returns
    -------
    int
        Ticks per frame, at least 1; :class:`UserError` when the tick is not a whole multiple
        of the frame rate.
    """
    r = tick_hz / rig.pwm_frame_hz
    k = int(round(r))
    if k < 1 or abs(r - k) > 1e-9 * max(1.0, r):
        raise UserError(
            f"tick {tick_hz} Hz is not a whole multiple of the servo frame rate "
            f"{rig.pwm_frame_hz} Hz ([servo] pwm_frame_hz): the frame-hold analysis "
            "needs whole ticks per frame"
        )
    return k


def frame_hold_loop_matrix(Phi_p, Gamma_p, C_p, ctrl: dict, ratio: int) -> np.ndarray:
    """Monodromy (one servo frame) of the loop with observer and the PWM frame hold.

    State z = [x, x^, u_held]. At a frame edge the servo latches the firmware's command of that
    tick, u_held = -K x^; over the frame's ``ratio`` ticks the plant gets u_held while the
    observer, as in the firmware, is fed the command it computed each tick (-K x^)::

        x+ = Phi x + Gamma u_held,   x^+ = L C x + (Phi_c - Gamma_c K - L C_c) x^

    Stability is the spectral radius of the returned matrix (per frame) below 1.

    Parameters
    ----------
    Phi_p, Gamma_p, C_p : numpy.ndarray
        The discrete plant at the tick (:func:`plant_discrete`), n states.
    ctrl : dict
        The controller's arrays (:func:`entry_arrays`).
    ratio : int
        Ticks per servo frame (:func:`frame_ratio`).

    Returns
    -------
    numpy.ndarray
        The (2n + 1) x (2n + 1) matrix that advances z by one frame.
    """
    n = Phi_p.shape[0]
    K = ctrl["K"].reshape(1, n)
    T = np.zeros((2 * n + 1, 2 * n + 1))
    T[:n, :n] = Phi_p
    T[:n, 2 * n :] = Gamma_p
    T[n : 2 * n, :n] = ctrl["L"] @ C_p
    T[n : 2 * n, n : 2 * n] = ctrl["Phi"] - ctrl["Gamma"].reshape(n, 1) @ K - ctrl["L"] @ ctrl["C"]
    T[2 * n, 2 * n] = 1.0
    J = np.eye(2 * n + 1)
    J[2 * n, :] = 0.0
    J[2 * n, n : 2 * n] = -K
    return np.linalg.matrix_power(T, ratio) @ J


def frame_hold_full_state_matrix(Phi_p, Gamma_p, K, ratio: int) -> np.ndarray:
    """Monodromy of full-state feedback with the frame hold: z = [x, u_held].

    Parameters
    ----------
    Phi_p, Gamma_p : numpy.ndarray
        The discrete plant at the tick, n states.
    K : array_like
        The regulator gain, n numbers.
    ratio : int
        Ticks per servo frame (:func:`frame_ratio`).

    Returns
    -------
    numpy.ndarray
        The (n + 1) x (n + 1) matrix that advances z by one frame.
    """
    n = Phi_p.shape[0]
    T = np.zeros((n + 1, n + 1))
    T[:n, :n] = Phi_p
    T[:n, n:] = Gamma_p
    T[n, n] = 1.0
    J = np.eye(n + 1)
    J[n, :] = 0.0
    J[n, :n] = -np.asarray(K).reshape(n)
    return np.linalg.matrix_power(T, ratio) @ J


def spectral_radius(M: np.ndarray) -> float:
    """Largest eigenvalue magnitude of a square matrix (below 1: the discrete loop is stable).

    Parameters
    ----------
    M : numpy.ndarray
        A square matrix, e.g. :func:`observer_loop_matrix`.

    Returns
    -------
    float
        max |eig(M)|.
    """
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def entry_arrays(entry, quantised: bool = False) -> dict:
    """numpy arrays of a :class:`aeroctl.gainset.GainEntry` (float or dequantised).

    Parameters
    ----------
    entry : aeroctl.gainset.GainEntry
        One schedule entry.
    quantised : bool
        Take the fixed-point numbers the firmware flies, dequantised (``True``), instead of the
        design's float matrices.

    Returns
    -------
    dict
        ``Phi`` (n x n), ``Gamma`` (n x 1), ``L`` (n x 2), ``C`` (2 x n) and ``K`` (1 x n).
    """
    src = (
        entry.dequantised()
        if quantised
        else {"Phi": entry.Phi, "Gamma": entry.Gamma, "L": entry.L, "C": entry.C, "K": entry.K}
    )
    n = entry.n_states
    return {
        "Phi": np.array(src["Phi"]),
        "Gamma": np.array(src["Gamma"]).reshape(n, 1),
        "L": np.array(src["L"]),
        "C": np.array(src["C"]),
        "K": np.array(src["K"]).reshape(1, n),
    }


def stable_interval(radius, U0: float, lo: float = SEARCH_FLOOR_MPS, hi: float = SEARCH_CEIL_MPS, step: float = 0.5):
    """The interval around U0 on which ``radius(U) < 1``, ends by Brent's method.

    Walks outward from U0 in ``step`` increments to bracket each end, then refines. An end
    that reaches the search limit is returned as that limit.

    Parameters
    ----------
    radius : callable(float) -> float
        Spectral radius of the loop at an airspeed [m/s].
    U0 : float
        Airspeed to start from [m/s] (normally the design airspeed).
    lo, hi : float
        Search limits [m/s].
    step : float
        Bracketing step [m/s]; an unstable notch narrower than this may be stepped over.

    Returns
    -------
    (float, float) or None
        The interval's ends [m/s], or None when the loop is not stable at U0.
    """
    f = lambda u: radius(u) - 1.0  # noqa: E731
    if not f(U0) < 0:
        return None

    def end(direction: float, limit: float) -> float:
        inside = U0
        while True:
            u = inside + direction * step
            if (u - limit) * direction >= 0:
                if f(limit) < 0:
                    return limit
                return brentq(f, min(inside, limit), max(inside, limit), xtol=1e-9, rtol=1e-12)
            if f(u) >= 0:
                return brentq(f, min(inside, u), max(inside, u), xtol=1e-9, rtol=1e-12)
            inside = u

    return end(-1.0, lo), end(1.0, hi)


def damping_ratios(z: np.ndarray, tick_hz: float) -> np.ndarray:
    """Damping ratio of each oscillatory discrete pole through s = ln(z) * tick (Im s > 0).

    Parameters
    ----------
    z : numpy.ndarray
        Discrete poles (eigenvalues of a loop matrix).
    tick_hz : float
        How often that matrix is applied [Hz] (the tick, or the frame rate for a monodromy).

    Returns
    -------
    numpy.ndarray
        -Re s / |s| of each pole in the upper half-plane (real poles are left out).
    """
    s = np.log(z.astype(complex)) * tick_hz
    s = s[s.imag > 1e-6]
    return -s.real / np.abs(s)


@dataclass
class ClosedLoopResult:
    """A closed-loop sweep of a gain set over airspeed."""

    speeds_mps: np.ndarray
    radius_observer: np.ndarray
    radius_full_state: np.ndarray
    eig_observer: list  # per speed: continuous-equivalent poles s = ln(z) tick
    eig_full_state: list
    damping_observer: np.ndarray  # least damping ratio of the oscillatory poles per speed
    stable_ranges_mps: list  # every stable interval in [umin, umax] (with observer)
    stable_range_mps: list | None  # the one containing the design airspeed(s)
    stable_range_full_state_mps: list | None
    min_damping_ratio: float | None  # over the grid speeds inside stable_range_mps
    critical_speed_mps: float | None  # where that minimum occurs
    design_speeds_mps: list
    valid_range_mps: list
    gainset: str = ""
    tick_hz: float = 1000.0
    notes: list = field(default_factory=list)

    def to_json(self) -> dict:
        """The stable ``--json`` keys: the figures by their field names, the sweep and notes."""
        d = {
            k: getattr(self, k)
            for k in (
                "gainset",
                "design_speeds_mps",
                "valid_range_mps",
                "stable_range_mps",
                "stable_ranges_mps",
                "stable_range_full_state_mps",
                "min_damping_ratio",
                "critical_speed_mps",
                "tick_hz",
            )
        }
        d["sweep_mps"] = [float(self.speeds_mps[0]), float(self.speeds_mps[-1]), len(self.speeds_mps)]
        d["notes"] = self.notes
        return d


class LoopEvaluator:
    """Closed-loop radius of a gain set at any plant airspeed (controller fixed or scheduled).

    ``frame_hold=True`` analyses the servo command path as flown: the PWM frame hold
    (:func:`frame_hold_loop_matrix`); the radius is then per tick, the frame monodromy's radius
    to the power 1/ratio, so it compares with the plain loop's. ``quantised=True`` uses the
    controller numbers the fixed-point firmware runs.
    """

    def __init__(self, rig: RigModel, gs, quantised: bool = False, frame_hold: bool = False):
        self.rig, self.gs = rig, gs
        self.ctrl = [entry_arrays(e, quantised) for e in gs.entries]
        self.ratio = frame_ratio(rig, gs.tick_hz) if frame_hold else 0

    def controller_index(self, U: float) -> int:
        """Entry covering U; outside the set's range the nearest entry (a what-if: the firmware
        would not arm there)."""
        entries = self.gs.entries
        for k, e in enumerate(entries):
            if e.covers(U):
                return k
        if U < entries[0].airspeed_lo_mps:
            return 0
        if U >= entries[-1].airspeed_hi_mps:
            return len(entries) - 1
        # in a gap between entries (loader allows it): the nearer neighbour
        return min(
            range(len(entries)),
            key=lambda k: min(abs(U - entries[k].airspeed_lo_mps), abs(U - entries[k].airspeed_hi_mps)),
        )

    @property
    def steps_per_matrix(self) -> int:
        """Ticks one loop matrix advances (the frame ratio with the frame hold, else 1)."""
        return self.ratio or 1

    def matrices(self, U: float):
        Phi, Gamma, C = plant_discrete(self.rig, U, self.gs.tick_hz, self.gs.n_states)
        c = self.ctrl[self.controller_index(U)]
        if self.ratio:
            return (
                frame_hold_loop_matrix(Phi, Gamma, C, c, self.ratio),
                frame_hold_full_state_matrix(Phi, Gamma, c["K"], self.ratio),
            )
        return observer_loop_matrix(Phi, Gamma, C, c), full_state_matrix(Phi, Gamma, c["K"])

    def _per_tick(self, rho: float) -> float:
        return rho ** (1.0 / self.steps_per_matrix)

    def radius_observer(self, U: float) -> float:
        return self._per_tick(spectral_radius(self.matrices(U)[0]))

    def radius_full_state(self, U: float) -> float:
        return self._per_tick(spectral_radius(self.matrices(U)[1]))


def _intervals(speeds, radius, fn):
    """All stable intervals on the grid, each end refined by bracketing."""
    out = []
    stable = radius < 1.0
    f = lambda u: fn(u) - 1.0  # noqa: E731
    i = 0
    n = len(speeds)
    while i < n:
        if not stable[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and stable[j + 1]:
            j += 1
        a = float(speeds[i]) if i == 0 else brentq(f, speeds[i - 1], speeds[i], xtol=1e-9)
        b = float(speeds[j]) if j == n - 1 else brentq(f, speeds[j], speeds[j + 1], xtol=1e-9)
        out.append([a, b])
        i = j + 1
    return out


def _containing(ranges, speeds_design):
    best, score = None, 0
    for r in ranges:
        k = sum(1 for u in speeds_design if r[0] <= u <= r[1])
        if k > score:
            best, score = r, k
    return best


def sweep_gainset(
    rig: RigModel,
    gs,
    umin: float = 0.5,
    umax: float = 40.0,
    n: int = 157,
    progress=None,
    frame_hold: bool = True,
    quantised: bool = True,
) -> ClosedLoopResult:
    """Closed-loop eigenvalues of a gain set on n airspeeds in [umin, umax].

    Parameters
    ----------
    rig : RigModel
        The plant model (normally the gain set's own model file).
    gs : aeroctl.gainset.GainSet
        The gain set; at each airspeed the entry covering it is the controller.
    umin, umax : float
        Sweep range [m/s]; interval ends are refined by root bracketing.
    n : int
        Grid points (the grid only brackets; it does not set the precision of the ends).
    progress : callable(i, n, U) or None
        Called after each grid point (e.g. :func:`aeroctl.flutter.progress_printer`).
    frame_hold, quantised : bool
        Analyse the loop as flown (default): the servo's PWM frame hold on the tick-rate
        controller, and the quantised controller numbers. ``False`` gives the plain
        single-rate loop of the design model (the paper's analysis).

    Returns
    -------
    ClosedLoopResult
        Radii, poles and damping on the grid, the stable interval(s) around the design airspeeds
        and the least damping ratio in the stable range.
    """
    if not (math.isfinite(umin) and math.isfinite(umax)) or umin <= 0 or umin >= umax:
        raise UserError(f"sweep range must satisfy 0 < umin < umax, got [{umin}, {umax}]")
    if not 3 <= n <= 20000:
        raise UserError(f"number of sweep points must be in 3..20000, got {n}")
    ev = LoopEvaluator(rig, gs, quantised=quantised, frame_hold=frame_hold)
    rate = gs.tick_hz / ev.steps_per_matrix  # how often one loop matrix is applied [Hz]
    speeds = np.linspace(umin, umax, n)
    r_obs, r_fs, e_obs, e_fs, damp = [], [], [], [], []

    def poles(z):
        z = z[np.abs(z) > 1e-12]  # the frame latch's exact zeros have no continuous pole
        return z, np.log(z.astype(complex)) * rate

    for i, U in enumerate(speeds):
        Mo, Mf = ev.matrices(float(U))
        zo, so_ = poles(np.linalg.eigvals(Mo))
        zf, sf_ = poles(np.linalg.eigvals(Mf))
        r_obs.append(ev._per_tick(float(np.max(np.abs(zo)))))
        r_fs.append(ev._per_tick(float(np.max(np.abs(zf)))))
        e_obs.append(so_)
        e_fs.append(sf_)
        d = damping_ratios(zo, rate)
        damp.append(float(np.min(d)) if d.size else math.nan)
        if progress and (i % 20 == 0 or i == n - 1):
            progress(i + 1, n, float(U))
    r_obs, r_fs, damp = np.array(r_obs), np.array(r_fs), np.array(damp)
    ranges = _intervals(speeds, r_obs, ev.radius_observer)
    ranges_fs = _intervals(speeds, r_fs, ev.radius_full_state)
    design = gs.design_speeds_mps
    rng = _containing(ranges, design)
    rng_fs = _containing(ranges_fs, design)
    min_d = crit = None
    if rng is not None:
        inside = (speeds >= rng[0]) & (speeds <= rng[1]) & np.isfinite(damp)
        if inside.any():
            k = int(np.argmin(np.where(inside, damp, np.inf)))
            min_d, crit = float(damp[k]), float(speeds[k])
    notes = []
    if rng is not None and rng[0] <= umin:
        notes.append(f"stable down to the sweep start {umin} m/s (lower end not reached)")
    if rng is not None and rng[1] >= umax:
        notes.append(f"stable up to the sweep end {umax} m/s (upper end not reached)")
    if frame_hold:
        notes.append(
            f"servo PWM frame hold: the command is latched every {ev.ratio} ticks "
            f"({rig.pwm_frame_hz:g} Hz frames); poles are per frame, aliased above "
            f"{rig.pwm_frame_hz / 2:g} Hz"
        )
    lo, hi = gs.valid_range_mps
    return ClosedLoopResult(
        speeds_mps=speeds,
        radius_observer=r_obs,
        radius_full_state=r_fs,
        eig_observer=e_obs,
        eig_full_state=e_fs,
        damping_observer=damp,
        stable_ranges_mps=ranges,
        stable_range_mps=rng,
        stable_range_full_state_mps=rng_fs,
        min_damping_ratio=min_d,
        critical_speed_mps=crit,
        design_speeds_mps=list(design),
        valid_range_mps=[lo, hi],
        gainset=gs.source,
        tick_hz=gs.tick_hz,
        notes=notes,
    )


def plot_closed_loop(res: ClosedLoopResult, path, title: str = "", held_range_mps=None) -> None:
    """Closed-loop root locus over airspeed (like Fig. 4 of Block & Gilliatt) and radius/damping.

    Left: continuous-equivalent poles s = ln(z) * tick of the loop with observer, coloured by
    airspeed, zoomed on the aeroelastic region; full-state poles as small grey dots. Right:
    spectral radius margin and least damping ratio against airspeed, stable interval shaded.

    Parameters
    ----------
    res : ClosedLoopResult
        What :func:`sweep_gainset` found.
    path : str or Path
        The PNG file to write (its folder must exist).
    title : str
        Added to the locus panel's title (e.g. the gain set's name).
    held_range_mps : (float, float) or None
        The nonlinear held range to mark beside the linear stable range.
    """
    from .plots import locus_figure

    plt, fig, ax, axr, axd = locus_figure()
    U = res.speeds_mps
    uu = np.concatenate([np.full(len(s), u) for s, u in zip(res.eig_observer, U)])
    ss = np.concatenate(res.eig_observer)
    sf = np.concatenate(res.eig_full_state)
    keep = (ss.imag >= 0) & (np.abs(ss) < 160)
    keepf = (sf.imag >= 0) & (np.abs(sf) < 160)
    ax.scatter(sf.real[keepf], sf.imag[keepf], s=2, c="0.75", label="full-state feedback")
    sc = ax.scatter(
        ss.real[keep], ss.imag[keep], c=uu[keep], cmap="viridis", s=6, vmin=U[0], vmax=U[-1], label="with observer"
    )
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(max(-160, float(np.min(ss.real[keep])) - 5), 10)
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.set_title("closed-loop root locus, upper half-plane" + (f" — {title}" if title else ""))
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=ax, label="airspeed U [m/s]")
    decay_o = -np.log(res.radius_observer) * res.tick_hz
    decay_f = -np.log(res.radius_full_state) * res.tick_hz
    bottom = min(-5.0, float(np.min(decay_o)) - 1)
    fs_label = "full-state"
    if float(np.max(decay_f)) < bottom:
        fs_label += f" (off scale, {float(np.max(decay_f)):.0f} 1/s at best: unstable everywhere)"
    axr.plot(U, decay_o, label="with observer")
    axr.plot(U, decay_f, "--", label=fs_label)
    axr.axhline(0, color="k", lw=0.8)
    axr.set_ylabel("slowest decay rate -ln(rho)·tick [1/s]")
    axr.set_ylim(bottom, max(float(np.max(decay_o)), float(np.max(decay_f)), 1.0) * 1.1)
    axr.grid(alpha=0.3)
    axd.plot(U, res.damping_observer)
    axd.axhline(0, color="k", lw=0.8)
    axd.set_ylabel("least damping ratio")
    axd.set_xlabel("airspeed U [m/s]")
    axd.grid(alpha=0.3)
    for k, a in enumerate((axr, axd)):
        if res.stable_range_mps:
            lo, hi = res.stable_range_mps
            a.axvspan(lo, hi, color="g", alpha=0.08, label=f"stable (linear) {lo:.1f}-{hi:.1f} m/s" if k == 0 else None)
        if held_range_mps:
            lo, hi = held_range_mps
            a.axvspan(
                lo,
                hi,
                ymin=0.0,
                ymax=0.06,
                color="tab:orange",
                alpha=0.6,
                label=f"held (nonlinear SIL) {lo:.1f}-{hi:.1f} m/s" if k == 0 else None,
            )
        for j, u in enumerate(res.design_speeds_mps):
            a.axvline(u, color="r", ls=":", lw=0.8, label="design airspeeds" if k == 0 and j == 0 else None)
    axr.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
