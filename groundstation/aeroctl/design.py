"""Controller design: discrete LQR + steady-state Kalman predictor, gain schedule, fixed-point check.

After Block & Gilliatt (AIAA 97-0016) §"Control law design", done in discrete time at the
firmware tick:

1. ZOH discretisation of the design model A(U), B(U) at the tick: (Phi, Gamma, C).
2. LQR: ``K, S, _ = control.dlqr(Phi, Gamma, Q, R)``; u = -K x^. Q, R by Bryson's rule,
   weight = 1 / (largest allowed value)^2 (see :func:`default_weights` for the values).
   The continuous cost is discretised by scaling Q and R alike by the tick, which leaves K
   unchanged, so Q and R are used as they are.
3. Kalman predictor: ``L, P, _ = control.dlqe(Phi, I, C, QN, RN)``. In python-control 0.10.2
   ``dlqe`` solves ``dare(Phi', C', QN, RN)`` and returns L = Phi P C' (C P C' + RN)^-1 with P
   the one-step *prediction* covariance: exactly the predictor gain the firmware uses in
   x^+ = Phi x^ + Gamma u + L (y - C x^). (Tests check this identity and the DARE.)
   RN = diag(one encoder count^2) per channel; QN is the exact (Van Loan) discretisation of a
   continuous white process noise of PSD diag(W) on the states.
4. Fixed point: choose fractional bits from a range analysis, quantise, recompute the
   closed loop with the quantised numbers, refuse if unstable or the margin shrank too much.
5. A schedule repeats 1-4 at several airspeeds; each entry gets the airspeed interval on which
   it is used, inside the interval where its loop with observer is stable.
"""

from __future__ import annotations

import math
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from . import __version__
from .closedloop import (
    SEARCH_CEIL_MPS,
    SEARCH_FLOOR_MPS,
    discretize_zoh,
    observer_loop_matrix,
    plant_discrete,
    spectral_radius,
    stable_interval,
)
from .errors import UserError
from .gainset import CONVENTIONS, FORMAT, INPUT_NAMES, OUTPUT_NAMES, QKEYS, STATE_NAMES, dequantize, quantize
from .model import RigModel, lag_poles, state_space

DEFAULT_TICK_HZ = 1000.0
DEFAULT_MAX_MARGIN_LOSS = 0.05
# Headroom factor on signal ranges (x^, y, u) when choosing their Q formats.
SIGNAL_HEADROOM = 2.0


# ---------------------------------------------------------------------------------------------
# Weights


@dataclass
class DesignWeights:
    """Designer inputs: Bryson "largest allowed values" and the Kalman process noise.

    ``largest`` maps each state name to its largest allowed value in SI units (``inf`` = the
    state is not weighted); ``input_largest_rad`` is the flap command's. ``process_psd`` maps
    state names to the PSD of a white noise driving that state's derivative [unit^2/s].
    """

    largest: dict
    input_largest_rad: float
    process_psd: dict

    def Q(self, names) -> np.ndarray:
        return np.diag([0.0 if math.isinf(self.largest[k]) else 1.0 / self.largest[k] ** 2 for k in names])

    def R(self) -> np.ndarray:
        return np.array([[1.0 / self.input_largest_rad**2]])

    def W(self, names) -> np.ndarray:
        return np.diag([float(self.process_psd.get(k, 0.0)) for k in names])


def default_weights(rig: RigModel, n_states: int = 12) -> DesignWeights:
    """The paper's weights, and documented choices for what the paper leaves open.

    * h: 0.005 m (the paper's choice, not the 0.04 m travel); alpha: the pitch travel
      (28 deg); beta and the input beta_com: the flap travel (32 deg).
    * velocities h_dot, alpha_dot and beta_dot: **not weighted** (largest value inf). Weighting
      them (e.g. limit amplitude x flutter frequency) moved the regulator poles by < 5 % and
      only adds arbitrary numbers; the servo rate limit is handled by the servo shaping.
    * lag states (zeta_*, w_*): **not weighted**; they are aerodynamic memory, not a physical
      quantity with a limit. The Riccati equation only needs (Phi, Gamma) stabilizable.
    * process noise PSD: h_dot 1e-6 m^2/s^3 and alpha_dot 3e-2 rad^2/s^3 (random plunge force
      and pitch moment, e.g. turbulence), nothing elsewhere. At 19.06 m/s and 1 kHz this puts
      the observer's slowest oscillatory pole about 4x faster than the regulator's (the paper
      aims for 3-4x) and keeps the loop with observer stable to about 24.7 m/s (a 10x smaller
      alpha_dot PSD gives 3x but loses the loop at 23.6 m/s).

    Parameters
    ----------
    rig : RigModel
        The rig model (its travels).
    n_states : int
        12 or 8: which model's state names the weights are for.

    Returns
    -------
    DesignWeights
        The weights, every state named.
    """
    names = STATE_NAMES[n_states]
    largest = {k: math.inf for k in names}
    largest["h"] = 0.005
    largest["alpha"] = rig.pitch_travel_rad
    largest["beta"] = rig.flap_travel_rad
    psd = {k: 0.0 for k in names}
    psd["h_dot"] = 1e-6
    psd["alpha_dot"] = 3e-2
    return DesignWeights(largest=largest, input_largest_rad=rig.flap_travel_rad, process_psd=psd)


def _positive_or_inf(where: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or not v > 0:
        raise UserError(f"{where} must be a number > 0 (or inf for no weight), got {v!r}")
    return float(v)


def apply_weight_overrides(
    w: DesignWeights, largest: dict | None = None, psd: dict | None = None, where: str = ""
) -> DesignWeights:
    """A copy of ``w`` with some largest-allowed values and process-noise PSDs replaced.

    Parameters
    ----------
    w : DesignWeights
        The weights to start from.
    largest : dict of str to float or None
        State name (or ``beta_com``) -> largest allowed value, SI units, ``inf`` for no weight
        (not for ``beta_com``: R must be > 0).
    psd : dict of str to float or None
        State name -> process-noise PSD (>= 0).
    where : str
        Prefix of the errors (e.g. the options or file the values came from).

    Returns
    -------
    DesignWeights
        The new weights; an unknown name or a bad value is a :class:`UserError`.
    """
    out = DesignWeights(dict(w.largest), w.input_largest_rad, dict(w.process_psd))
    for k, v in (largest or {}).items():
        if k == INPUT_NAMES[0]:
            out.input_largest_rad = _positive_or_inf(f"{where}largest {k}", v)
            if math.isinf(out.input_largest_rad):
                raise UserError(f"{where}largest {k} must be finite (R must be > 0)")
        elif k in out.largest:
            out.largest[k] = _positive_or_inf(f"{where}largest {k}", v)
        else:
            raise UserError(
                f"{where}unknown weight name {k!r}; use one of {', '.join(list(out.largest) + list(INPUT_NAMES))}"
            )
    for k, v in (psd or {}).items():
        if k not in out.process_psd:
            raise UserError(f"{where}unknown process-noise state {k!r}; use one of {', '.join(out.process_psd)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise UserError(f"{where}process noise {k} must be a finite number >= 0, got {v!r}")
        out.process_psd[k] = float(v)
    return out


def load_weights(path: str | Path, base: DesignWeights) -> DesignWeights:
    """Apply a weights file (``gains/weights/*.toml``) to ``base``.

    Format: ``[largest]`` state-name (or ``beta_com``) = largest allowed value, SI units,
    ``inf`` for no weight; ``[process_psd]`` state-name = PSD. Keys not given keep ``base``.

    Parameters
    ----------
    path : str or Path
        The weights file.
    base : DesignWeights
        The weights it changes (normally :func:`default_weights`).

    Returns
    -------
    DesignWeights
        A copy of ``base`` with the file's values; an unknown table, name or bad value is a
        :class:`UserError` naming the file.
    """
    p = Path(path)
    from .fileio import load_toml_file

    raw = load_toml_file(p, "weights file")
    for k in raw:
        if k not in ("largest", "process_psd", "meta"):
            raise UserError(f"weights file {p}: unknown table [{k}] (use [largest], [process_psd])")
    for k in ("largest", "process_psd"):
        if k in raw and not isinstance(raw[k], dict):
            raise UserError(f"weights file {p}: [{k}] must be a table")
    return apply_weight_overrides(base, raw.get("largest"), raw.get("process_psd"), where=f"weights file {p}: ")


def measurement_noise(rig: RigModel) -> np.ndarray:
    """RN = diag((one plunge count)^2, (one pitch count)^2), as the paper.

    Parameters
    ----------
    rig : RigModel
        The rig model (its encoder resolutions).

    Returns
    -------
    numpy.ndarray
        The 2 x 2 measurement noise covariance [m^2, rad^2].
    """
    return np.diag([rig.plunge_m_per_count**2, rig.pitch_rad_per_count**2])


def process_noise_discrete(A: np.ndarray, W: np.ndarray, dt: float) -> np.ndarray:
    """Exact discrete covariance of continuous white noise of PSD W over one tick (Van Loan):
    QN = integral_0^dt exp(A t) W exp(A' t) dt.

    Parameters
    ----------
    A : numpy.ndarray
        Continuous state matrix, n x n.
    W : numpy.ndarray
        PSD of the noise on each state's derivative, n x n (diagonal in practice).
    dt : float
        The tick [s].

    Returns
    -------
    numpy.ndarray
        QN, n x n, symmetric.
    """
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = W
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[n:, n:].T
    QN = Phi @ E[:n, n:]
    return 0.5 * (QN + QN.T)


# ---------------------------------------------------------------------------------------------
# One design point


@dataclass
class PointDesign:
    """Discrete LQR + Kalman predictor at one airspeed. Matrices are numpy arrays."""

    airspeed_mps: float
    tick_hz: float
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    K: np.ndarray  # 1 x n
    L: np.ndarray  # n x 2
    S: np.ndarray  # DARE solution of the LQR
    P: np.ndarray  # prediction covariance of the Kalman filter
    Q: np.ndarray
    R: np.ndarray
    QN: np.ndarray
    RN: np.ndarray
    regulator_poles: np.ndarray
    observer_poles: np.ndarray
    observer_speed_ratio: float

    def controller(self) -> dict:
        return {"Phi": self.Phi, "Gamma": self.Gamma, "L": self.L, "C": self.C, "K": self.K}


def _moved_poles(z: np.ndarray, z_open: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """Poles the feedback moved (not also open-loop poles: those are the uncontrollable or
    unobservable repeated lag modes of the 12-state model, which no gain can move)."""
    return np.array([x for x in z if np.min(np.abs(z_open - x)) > tol])


def observer_speed_ratio(reg: np.ndarray, obs: np.ndarray, z_open: np.ndarray, tick_hz: float) -> float:
    """How much faster the observer is than the regulator.

    Ratio of the slowest decay rate -Re(s), s = ln(z) tick, among the *oscillatory* poles each
    design moved: the real poles left are the aerodynamic lag modes, which set neither the
    flutter-mode speed of the regulator nor that of the observer.

    Parameters
    ----------
    reg : numpy.ndarray
        Poles of the regulator loop, eig(Phi - Gamma K).
    obs : numpy.ndarray
        Poles of the observer, eig(Phi - L C).
    z_open : numpy.ndarray
        Poles of the open-loop plant, eig(Phi) (a pole neither design moved is left out).
    tick_hz : float
        The tick [Hz].

    Returns
    -------
    float
        slowest(observer) / slowest(regulator); NaN when either has no oscillatory pole.
    """

    def slowest(z):
        moved = _moved_poles(z, z_open)
        # a zero-feedback design moves no pole: compare the observer with the plant itself
        s = np.log((moved if moved.size else z).astype(complex)) * tick_hz
        s = s[np.abs(s.imag) > 1e-6]
        return float(np.min(-s.real)) if s.size else math.nan

    return slowest(obs) / slowest(reg)


def design_point(
    rig: RigModel,
    airspeed_mps: float,
    tick_hz: float = DEFAULT_TICK_HZ,
    weights: DesignWeights | None = None,
    n_states: int = 12,
    feedback: bool = True,
) -> PointDesign:
    """Discrete LQR and Kalman predictor for the rig at one airspeed.

    Parameters
    ----------
    rig : RigModel
        The rig model.
    airspeed_mps : float
        Design airspeed U [m/s].
    tick_hz : float
        Firmware tick; the model is discretised by ZOH at 1/tick_hz.
    weights : DesignWeights, optional
        Default :func:`default_weights`.
    n_states : {12, 8}
        The design model: Jones aerodynamic lags (12, the state contract) or 8 states.
    feedback : bool
        ``False``: K = 0, the observer alone, for arming without control to excite the
        open-loop rig.

    Returns
    -------
    PointDesign
        K with u = -K x^, L the predictor gain (x^+ = Phi x^ + Gamma u + L (y - C x^)).

    Example
    -------
    >>> d = design_point(load_model("gains/models/nata-1997.toml"), 19.06)   # doctest: +SKIP
    >>> 3 < d.observer_speed_ratio < 4                                       # doctest: +SKIP
    True
    """
    import control

    if not (math.isfinite(tick_hz) and 10.0 <= tick_hz <= 100_000.0):
        raise UserError(f"--tick-hz must be in [10, 100000] Hz, got {tick_hz}")
    if not (math.isfinite(airspeed_mps) and 0.5 <= airspeed_mps <= SEARCH_CEIL_MPS):
        raise UserError(f"design airspeed must be in [0.5, {SEARCH_CEIL_MPS}] m/s, got {airspeed_mps}")
    weights = weights or default_weights(rig, n_states)
    names = STATE_NAMES[n_states]
    dt = 1.0 / tick_hz
    A, B, C, _ = state_space(rig, airspeed_mps, n_states)
    Phi, Gamma = discretize_zoh(A, B, dt)
    Q, R = weights.Q(names), weights.R()
    K, S, reg = control.dlqr(Phi, Gamma, Q, R)
    RN = measurement_noise(rig)
    QN = process_noise_discrete(A, weights.W(names), dt)
    L, P, obs = control.dlqe(Phi, np.eye(len(names)), C, QN, RN)
    K, L = np.asarray(K), np.asarray(L)
    if not feedback:
        K = np.zeros_like(K)
    z_open = np.linalg.eigvals(Phi)
    reg = np.linalg.eigvals(Phi - Gamma @ K)
    obs = np.linalg.eigvals(Phi - L @ C)
    return PointDesign(
        airspeed_mps=float(airspeed_mps),
        tick_hz=float(tick_hz),
        Phi=Phi,
        Gamma=Gamma,
        C=C,
        K=K,
        L=L,
        S=np.asarray(S),
        P=np.asarray(P),
        Q=Q,
        R=R,
        QN=QN,
        RN=RN,
        regulator_poles=reg,
        observer_poles=obs,
        observer_speed_ratio=observer_speed_ratio(reg, obs, z_open, tick_hz),
    )


# ---------------------------------------------------------------------------------------------
# Fixed point


def state_bounds(rig: RigModel, u_low_mps: float, n_states: int = 12) -> np.ndarray:
    """Largest magnitude each state estimate can reach in operation (for the Q format of x^).

    Positions: the hard stops (h 0.04 m, alpha 28 deg) and the flap travel. Velocities: that
    amplitude at 5 Hz, twice the highest rig mode (h 1.26 m/s, alpha 15 rad/s); the flap rate
    of the *linear* servo model, omega_servo x travel (28 rad/s), since x^ follows the model,
    not the rate-limited servo. Lag states: zeta' = -p zeta + q gives |zeta| <= |q|max / p,
    with p at the lowest airspeed the entry is used at; for the 8-state w_i the downwash bound
    |Q| <= U alpha + |h'| + b(1/2-a)|alpha'| + ... is bounded the same way.

    Parameters
    ----------
    rig : RigModel
        The rig model.
    u_low_mps : float
        The lowest airspeed the entry is used at [m/s].
    n_states : int
        12 or 8.

    Returns
    -------
    numpy.ndarray
        One bound per state, in the state contract's order and units.
    """
    w5 = 2 * math.pi * 5.0
    qmax = np.array([rig.plunge_travel_m, rig.pitch_travel_rad, rig.flap_travel_rad])
    vmax = np.array([qmax[0] * w5, qmax[1] * w5, qmax[2] * rig.servo_wn])
    p = lag_poles(rig, max(u_low_mps, SEARCH_FLOOR_MPS))
    if n_states == 12:
        lag = np.concatenate([qmax / p[0], qmax / p[1]])
    else:
        U = SEARCH_CEIL_MPS
        from .model import t_functions

        T = t_functions(rig.c, rig.a)
        Qmax = (
            U * qmax[1]
            + vmax[0]
            + rig.b * (0.5 - rig.a) * vmax[1]
            + U * T["T10"] / math.pi * qmax[2]
            + rig.b * T["T11"] / (2 * math.pi) * vmax[2]
        )
        lag = Qmax / p
    return np.concatenate([qmax, vmax, lag])


def _frac_for(max_abs: float, cap: int = 31) -> int:
    """Most fractional bits f <= cap with round(max_abs 2^f) < 2^31 - 1 (no saturation)."""
    if max_abs == 0:
        return cap
    f = cap
    while f > 0 and math.floor(math.ldexp(max_abs, f) + 0.5) >= 2**31 - 1:
        f -= 1
    return f


def choose_qformats(d: PointDesign, x_bound: np.ndarray, rig: RigModel) -> tuple[dict, dict]:
    """Fractional bits per matrix and signal from a range analysis.

    Signals: x^ covers max(x_bound), y the larger travel, u the flap travel, each with a
    headroom factor of 2 (the int32 value saturates, never wraps). Matrices: as many bits as
    their largest entry allows without saturating, then reduced until each int64 accumulator
    (the sum of |M_ij| |v_j| 2^(f_M + f_v) over a row, as in obs_fixed.c / ctl_fixed.c) stays
    below 2^62.

    Parameters
    ----------
    d : PointDesign
        The design to quantise.
    x_bound : numpy.ndarray
        Largest magnitude of each state estimate (:func:`state_bounds`).
    rig : RigModel
        The rig model (the travels bound y and u).

    Returns
    -------
    q : dict
        Fractional bits by key (``phi``, ``gamma``, ``l``, ``c``, ``k``, ``x``, ``y``, ``u``).
    analysis : dict
        The accumulator bits each matrix product uses.
    """
    y_bound = SIGNAL_HEADROOM * max(rig.plunge_travel_m, rig.pitch_travel_rad)
    u_bound = SIGNAL_HEADROOM * rig.flap_travel_rad
    x_max = SIGNAL_HEADROOM * float(np.max(x_bound))
    q = {"x": _frac_for(x_max), "y": _frac_for(y_bound), "u": _frac_for(u_bound)}
    xb = SIGNAL_HEADROOM * np.asarray(x_bound)
    mats = {  # matrix, fractional-bits key, bound vector of what it multiplies, its format
        "phi": (d.Phi, xb, q["x"]),
        "gamma": (d.Gamma, np.array([u_bound]), q["u"]),
        "l": (d.L, np.array([y_bound, y_bound]), q["y"]),
        "c": (d.C, xb, q["x"]),
        "k": (d.K, xb, q["x"]),
    }
    acc = {}
    for key, (M, vb, fv) in mats.items():
        f = _frac_for(float(np.max(np.abs(M))))
        row = float(np.max(np.abs(M) @ vb))
        while f > 0 and row * 2.0 ** (f + fv) >= 2.0**62:
            f -= 1
        q[key] = f
        acc[key] = math.log2(row * 2.0 ** (f + fv)) if row > 0 else 0.0
    return {k: q[k] for k in QKEYS}, {"accumulator_log2_max": max(acc.values()), "accumulator_log2": acc}


def quantised_controller(d: PointDesign, q: dict) -> dict:
    """The controller matrices after quantisation to the Q formats (as floats again).

    Parameters
    ----------
    d : PointDesign
        The float design to quantise.
    q : dict
        The fractional bits to quantise it with (:func:`choose_qformats`).

    Returns
    -------
    dict
        ``Phi``, ``Gamma``, ``L``, ``C``, ``K`` as the fixed-point firmware sees them.
    """

    def qm(M, f):
        return np.vectorize(lambda v: dequantize(quantize(float(v), f), f))(M)

    return {
        "Phi": qm(d.Phi, q["phi"]),
        "Gamma": qm(d.Gamma, q["gamma"]),
        "L": qm(d.L, q["l"]),
        "C": qm(d.C, q["c"]),
        "K": qm(d.K, q["k"]),
    }


def slowest_oscillatory_decay(M: np.ndarray, tick_hz: float) -> float:
    """Smallest decay rate -Re(s), s = ln(z) tick, of the oscillatory poles of a discrete loop.

    The stability margin the quantised check compares: the spectral radius itself is set by the
    real lag poles of the plant (about -0.0455 U/b), which no controller number can move, so it
    would hide what quantisation does to the flutter modes.

    "Oscillatory" means |Im s| above 2 pi x 0.5 Hz: the aeroelastic modes all lie above 1 Hz,
    while the 12-state model's repeated (triple) real lag poles, perturbed by the quantisation
    of Phi, split into pairs whose imaginary part grows like eps^(1/3); counting those would
    report the lag pole's decay rate as a lost margin.

    Parameters
    ----------
    M : numpy.ndarray
        The loop's one-tick matrix (:func:`aeroctl.closedloop.observer_loop_matrix`).
    tick_hz : float
        The tick [Hz].

    Returns
    -------
    float
        The slowest decay rate [1/s].
    """
    s = np.log(np.linalg.eigvals(M).astype(complex)) * tick_hz
    s = s[np.abs(s.imag) > 2 * np.pi * 0.5]
    return float(np.min(-s.real))


def quantised_check(d: PointDesign, q: dict, max_margin_loss: float) -> dict:
    """Closed loop (plant at the design airspeed, observer in the loop) with float and with
    quantised controller numbers.

    Raises :class:`UserError` if the quantised loop (or its observer or regulator alone) is not
    Schur stable, or if the slowest oscillatory decay rate (:func:`slowest_oscillatory_decay`)
    shrank by more than ``max_margin_loss`` (a fraction) against the float design.

    Parameters
    ----------
    d : PointDesign
        The float design, whose loop is the reference.
    q : dict
        The Q formats to check.
    max_margin_loss : float
        The largest relative loss of the slowest oscillatory decay rate allowed, in [0, 1).

    Returns
    -------
    dict
        The spectral radii (loop float and quantised, observer and regulator quantised), the
        decay rates and the margin loss, as stored in the entry's ``checks``.
    """
    Mf = observer_loop_matrix(d.Phi, d.Gamma, d.C, d.controller())
    cq = quantised_controller(d, q)
    Mq = observer_loop_matrix(d.Phi, d.Gamma, d.C, cq)
    rho_f, rho_q = spectral_radius(Mf), spectral_radius(Mq)
    rho_obs_q = spectral_radius(cq["Phi"] - cq["L"] @ cq["C"])
    rho_reg_q = spectral_radius(cq["Phi"] - cq["Gamma"] @ cq["K"])
    where = f"design at {d.airspeed_mps} m/s, Q formats {q}"
    if not rho_q < 1.0 or not rho_obs_q < 1.0 or not rho_reg_q < 1.0:
        raise UserError(
            f"{where}: the quantised closed loop is unstable (spectral radius "
            f"{rho_q:.9f}, observer {rho_obs_q:.9f}, regulator {rho_reg_q:.9f}); "
            "refusing to write the gain set"
        )
    m_f = slowest_oscillatory_decay(Mf, d.tick_hz)
    m_q = slowest_oscillatory_decay(Mq, d.tick_hz)
    loss = (m_f - m_q) / m_f
    if not loss <= max_margin_loss:
        raise UserError(
            f"{where}: quantisation shrank the slowest oscillatory decay rate from "
            f"{m_f:.4g} to {m_q:.4g} 1/s ({100 * loss:.2f} % > "
            f"{100 * max_margin_loss:g} %); refusing to write the gain set"
        )
    return {
        "loop_spectral_radius_float": rho_f,
        "loop_spectral_radius_quantised": rho_q,
        "observer_spectral_radius_quantised": rho_obs_q,
        "regulator_spectral_radius_quantised": rho_reg_q,
        "oscillatory_decay_float_per_s": m_f,
        "oscillatory_decay_quantised_per_s": m_q,
        "margin_loss": loss,
    }


# ---------------------------------------------------------------------------------------------
# Schedule and the gain-set document


def parse_speeds(text: str) -> list[float]:
    """``start:stop:step`` (stop included when on the grid) or a comma list, in m/s.

    Parameters
    ----------
    text : str
        The ``--schedule`` value, e.g. ``1:37:6`` or ``10,19.06,28``.

    Returns
    -------
    list of float
        The design airspeeds, strictly increasing, at most 64, each in [0.5, the search ceiling].
    """
    from .cliutil import parse_number

    def num(s):
        return parse_number(s, "--schedule")

    text = text.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise UserError(f"--schedule {text!r}: use start:stop:step or a comma list")
        a, b, s = (num(x) for x in parts)
        if s <= 0 or b <= a:
            raise UserError(f"--schedule {text!r}: need start < stop and step > 0")
        k = int(math.floor((b - a) / s + 1e-9))
        if k + 1 > 64:  # the firmware holds 8 entries; a file at most 64
            raise UserError(f"--schedule {text!r}: {k + 1 if k < 10**6 else 'millions of'} airspeeds, more than 64")
        speeds = [round(a + i * s, 9) for i in range(k + 1)]
    else:
        speeds = [num(x) for x in text.split(",") if x.strip()]
        if len(speeds) > 64:
            raise UserError(f"--schedule: {len(speeds)} airspeeds, more than 64")
    if not speeds:
        raise UserError("--schedule: no airspeeds given")
    if any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise UserError(f"--schedule: airspeeds must be strictly increasing, got {speeds}")
    if len(speeds) > 64:
        raise UserError(f"--schedule: {len(speeds)} airspeeds, more than 64")
    for u in speeds:
        if not 0.5 <= u <= SEARCH_CEIL_MPS:
            raise UserError(f"--schedule: airspeed {u} outside [0.5, {SEARCH_CEIL_MPS}] m/s")
    return speeds


def entry_stable_interval(rig: RigModel, d: PointDesign, n_states: int = 12):
    """Airspeed interval on which this design's loop with observer and the servo's PWM frame
    hold is stable (plant at U).

    Parameters
    ----------
    rig : RigModel
        The rig model.
    d : PointDesign
        The design.
    n_states : int
        12 or 8 (the plant model the loop is closed around).

    Returns
    -------
    (float, float)
        The interval's ends [m/s]; a :class:`UserError` when the loop is not stable at its own
        design airspeed.
    """
    from .closedloop import frame_hold_loop_matrix, frame_ratio

    ctrl = d.controller()
    ratio = frame_ratio(rig, d.tick_hz)

    def radius(U):
        # the loop as flown: the servo latches the command at its PWM frame rate
        Phi, Gamma, C = plant_discrete(rig, U, d.tick_hz, n_states)
        return spectral_radius(frame_hold_loop_matrix(Phi, Gamma, C, ctrl, ratio)) ** (1.0 / ratio)

    iv = stable_interval(radius, d.airspeed_mps)
    if iv is None:
        raise UserError(
            f"design at {d.airspeed_mps} m/s: the loop with observer is not stable at its own design airspeed"
        )
    return iv


def schedule_intervals(speeds: list[float], stable: list[tuple]) -> list[tuple]:
    """Validity interval [lo, hi) of each entry.

    Single entry: its stable interval rounded inward to 1 mm/s. Schedule: neighbours switch at
    the midpoint of their design speeds, moved into the overlap of their stable intervals if
    needed; the ends are the outer entries' stable interval ends. A gap (no overlap) is an error.

    Parameters
    ----------
    speeds : list of float
        The design airspeeds, increasing [m/s].
    stable : list of (float, float)
        Each design's stable interval (:func:`entry_stable_interval`).

    Returns
    -------
    list of (float, float)
        Each entry's [lo, hi) [m/s], adjacent entries sharing their boundary.
    """

    def inward(a, b):
        return math.ceil(a * 1000) / 1000, math.floor(b * 1000) / 1000

    n = len(speeds)
    bounds = [inward(*stable[0])[0]]
    for i in range(n - 1):
        a_next, b_this = stable[i + 1][0], stable[i][1]
        lo_ok, hi_ok = inward(a_next, b_this)
        if lo_ok >= hi_ok:
            raise UserError(
                f"schedule gap: the {speeds[i]} m/s design is stable up to "
                f"{b_this:.3f} m/s, the {speeds[i + 1]} m/s design only from "
                f"{a_next:.3f} m/s; add a design point in between"
            )
        mid = round(0.5 * (speeds[i] + speeds[i + 1]), 3)
        bounds.append(min(max(mid, lo_ok), hi_ok))
    bounds.append(inward(*stable[-1])[1])
    for i in range(n):
        if not bounds[i] <= speeds[i] <= bounds[i + 1]:
            raise UserError(
                f"schedule: the {speeds[i]} m/s design would be used only on "
                f"[{bounds[i]}, {bounds[i + 1]}) m/s, which excludes its own design "
                "airspeed; space the design points differently"
            )
    return [(bounds[i], bounds[i + 1]) for i in range(n)]


def _tool_versions() -> dict:
    import control
    import scipy

    return {
        "aeroctl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
    }


def _floats(M) -> list:
    a = np.asarray(M, dtype=float)
    if a.ndim == 1:
        return [float(v) for v in a]
    return [[float(v) for v in row] for row in a]


@dataclass
class DesignResult:
    """A designed gain-set document (ready for :func:`aeroctl.gainset.write_gainset`) and the
    point designs behind it."""

    doc: dict
    points: list = field(default_factory=list)
    stable_intervals: list = field(default_factory=list)


def design_gainset(
    rig: RigModel,
    speeds: list[float],
    name: str,
    model_file: str,
    tick_hz: float = DEFAULT_TICK_HZ,
    weights: DesignWeights | None = None,
    n_states: int = 12,
    max_margin_loss: float = DEFAULT_MAX_MARGIN_LOSS,
    q_override: dict | None = None,
    description: str = "",
    command: str = "",
    feedback: bool = True,
) -> DesignResult:
    """Design every schedule point, assign intervals, quantise and check; build the document.

    Parameters
    ----------
    rig : RigModel
        The rig model.
    speeds : list of float
        Design airspeeds [m/s] (:func:`parse_speeds`).
    name : str
        The gain set's name (1-31 of ``[A-Za-z0-9._-]``).
    model_file : str
        The model file as recorded in ``[meta]`` (relative to the repository).
    tick_hz : float
        The firmware tick [Hz].
    weights : DesignWeights or None
        Default :func:`default_weights`.
    n_states : int
        12 or 8.
    max_margin_loss : float
        The quantised check's limit (:func:`quantised_check`).
    q_override : dict or None
        Replaces chosen fractional bits (e.g. ``{"phi": 8}``), for studying how coarse a
        format may be; the quantised check still applies and refuses a bad one.
    description : str
        Free text for ``[meta]``.
    command : str
        The command line that made the set, for ``[meta]``.
    feedback : bool
        ``False``: a zero-feedback set (K = 0, :func:`design_point`).

    Returns
    -------
    DesignResult
        The document (without the analysis figures: :func:`apply_analysis`) and the point
        designs behind it.
    """
    from .gainset import NAME_RE

    if not NAME_RE.match(name):
        raise UserError(f"gain-set name must be 1-31 characters [A-Za-z0-9._-], got {name!r}")
    if not (math.isfinite(max_margin_loss) and 0 <= max_margin_loss < 1):
        raise UserError(f"--max-margin-loss must be in [0, 1), got {max_margin_loss}")
    weights = weights or default_weights(rig, n_states)
    names = STATE_NAMES[n_states]
    points = [design_point(rig, u, tick_hz, weights, n_states, feedback) for u in speeds]
    stable = [entry_stable_interval(rig, d, n_states) for d in points]
    intervals = schedule_intervals(speeds, stable)
    # One x^ format for the whole set (x^ carries over an entry switch): the widest bound.
    xb = state_bounds(rig, intervals[0][0], n_states)
    entries = []
    qx = None
    for d, (lo, hi), st in zip(points, intervals, stable):
        q, analysis = choose_qformats(d, xb, rig)
        if q_override:
            for k, v in q_override.items():
                if k not in QKEYS or not isinstance(v, int) or not 0 <= v <= 31:
                    raise UserError(
                        f"fractional-bits override {k}={v!r}: key must be one of {', '.join(QKEYS)} and value 0..31"
                    )
                q[k] = v
        qx = q["x"] if qx is None else qx
        q["x"] = qx
        checks = quantised_check(d, q, max_margin_loss)
        checks.update(
            {
                "observer_speed_ratio": d.observer_speed_ratio,
                "regulator_spectral_radius": spectral_radius(d.Phi - d.Gamma @ d.K),
                "observer_spectral_radius": spectral_radius(d.Phi - d.L @ d.C),
                "stable_interval_mps": [float(st[0]), float(st[1])],
                "accumulator_log2_max": analysis["accumulator_log2_max"],
            }
        )
        Gamma = d.Gamma[:, 0]
        K = d.K[0]
        quant = {
            "Phi": [[quantize(float(v), q["phi"]) for v in r] for r in d.Phi],
            "Gamma": [quantize(float(v), q["gamma"]) for v in Gamma],
            "L": [[quantize(float(v), q["l"]) for v in r] for r in d.L],
            "C": [[quantize(float(v), q["c"]) for v in r] for r in d.C],
            "K": [quantize(float(v), q["k"]) for v in K],
        }
        entries.append(
            {
                "design_airspeed_mps": float(d.airspeed_mps),
                "airspeed_lo_mps": float(lo),
                "airspeed_hi_mps": float(hi),
                "Phi": _floats(d.Phi),
                "Gamma": _floats(Gamma),
                "L": _floats(d.L),
                "C": _floats(d.C),
                "K": _floats(K),
                "q": q,
                "quantised": quant,
                "checks": checks,
            }
        )
    W = weights.W(names)
    meta = {
        "format": FORMAT,
        "name": name,
        "description": description,
        "model_file": model_file,
        "model_name": rig.name,
        "model_sha256": rig.content_sha256,
        "tick_hz": float(tick_hz),
        "n_states": n_states,
        "state_names": list(names),
        "output_names": list(OUTPUT_NAMES),
        "input_names": list(INPUT_NAMES),
        "design_speeds_mps": [float(u) for u in speeds],
        "command": command,
        "tools": _tool_versions(),
        "conventions": dict(CONVENTIONS),
    }
    design = {
        "method": (
            "dlqr + dlqe (predictor) on the ZOH model at the tick"
            if feedback
            else "zero feedback (K = 0) + dlqe (predictor) on the ZOH model at the tick"
        ),
        "largest_allowed": {k: (v if math.isfinite(v) else 0.0) for k, v in weights.largest.items()},
        "largest_allowed_note": "Bryson: Q_ii = 1/largest^2; 0 here means not weighted",
        "input_largest_rad": weights.input_largest_rad,
        "Q_diag": [float(v) for v in np.diag(points[0].Q)],
        "R": float(points[0].R[0, 0]),
        "W_diag": [float(v) for v in np.diag(W)],
        "W_note": "process noise PSD on the state derivatives; QN = Van Loan discretisation",
        "RN_diag": [float(v) for v in np.diag(points[0].RN)],
        "max_margin_loss": float(max_margin_loss),
        "state_bounds": _floats(xb),
    }
    doc = {"meta": meta, "design": design, "entry": entries}
    return DesignResult(doc=doc, points=points, stable_intervals=stable)


# ---------------------------------------------------------------------------------------------
# The analysis of the loop as flown, written into the document

ANALYSIS_SWEEP_MPS = (0.5, 50.0, 199)


def apply_analysis(rig: RigModel, doc: dict, model_file, held: bool = True, progress=None):
    """Analyse a designed document as flown and write the figures into it (in place).

    ``stable_range_mps``: the linear loop with the servo's PWM frame hold and the quantised
    controller (:func:`aeroctl.closedloop.sweep_gainset`). ``held_range_mps``: the nonlinear
    SIL figure (:func:`aeroctl.heldrange.held_range`, firmware float and fixed builds against
    the plant, the documented releases). The set's valid interval is their intersection: the
    outer entries' intervals are clipped to it, and an entry whose interval lies outside it
    (it holds nowhere) is refused.

    Parameters
    ----------
    rig : RigModel
        The rig model.
    doc : dict
        The document of :func:`design_gainset`; changed in place.
    model_file : str or Path
        The model file the held-range runs fly.
    held : bool
        Run the nonlinear held range (``False``: the linear figures only, a study).
    progress : callable(i, n, U) or None
        Progress of the held-range search.

    Returns
    -------
    cl : aeroctl.closedloop.ClosedLoopResult
        The linear sweep.
    held : list of float or None
        The held range [m/s], or None without ``held``.
    """
    import tempfile

    from .closedloop import sweep_gainset
    from .gainset import load_gainset, write_gainset
    from .heldrange import HOLD_DURATION_S, RANGE_CEIL_MPS, held_range, releases_doc, valid_interval

    with tempfile.TemporaryDirectory(prefix="aeroctl-design-") as d:
        tmp = Path(d) / f"{doc['meta']['name']}.toml"
        # not verified over its stated intervals: they are what this analysis clips (an entry
        # that holds nowhere is refused below with that reason); the clipped document is
        # verified when it is written (write_gainset)
        write_gainset(dict(doc), tmp, force=True, verify=False)
        doc.pop("hash", None)
        gs = load_gainset(tmp, verify=False)
        cl = sweep_gainset(rig, gs, *ANALYSIS_SWEEP_MPS)
        hr = None
        if held:
            hr = held_range(tmp, gs.design_speeds_mps, lo=0.5, hi=RANGE_CEIL_MPS, model=model_file, progress=progress)
    des = doc["design"]
    des["stable_range_mps"] = cl.stable_range_mps
    des["stable_range_note"] = (
        "linear loop with observer, the servo's PWM frame hold and the quantised controller (aeroctl closedloop)"
    )
    if cl.stable_range_mps is None:
        raise UserError(
            "the loop as flown (frame hold, quantised) is stable nowhere around the "
            "design airspeeds; refusing to write the gain set"
        )
    valid = list(cl.stable_range_mps)
    if hr is not None:
        des["held_range_mps"] = hr.held_range_mps
        rel = releases_doc()
        des["held_release_names"] = [r["name"] for r in rel]
        des["held_release_h_m"] = [r["h_m"] for r in rel]
        des["held_release_alpha_rad"] = [r["alpha_rad"] for r in rel]
        des["held_duration_s"] = HOLD_DURATION_S
        des["held_note"] = (
            "nonlinear SIL: firmware float and fixed builds against hostsim, "
            "every release decays without a trip (aeroctl.heldrange)"
        )
        valid = valid_interval(cl.stable_range_mps, hr.held_range_mps)
        if valid is None:
            raise UserError(
                f"the set holds the releases nowhere inside its linear stable range "
                f"(held {hr.held_range_mps}, stable {cl.stable_range_mps}); refusing "
                "to write the gain set"
            )
    des["valid_range_mps"] = valid
    entries = doc["entry"]
    lo_v, hi_v = math.ceil(valid[0] * 1000) / 1000, math.floor(valid[1] * 1000) / 1000
    for e in entries:
        if e["airspeed_hi_mps"] <= lo_v or e["airspeed_lo_mps"] >= hi_v:
            raise UserError(
                f"the {e['design_airspeed_mps']} m/s entry (used on "
                f"[{e['airspeed_lo_mps']}, {e['airspeed_hi_mps']}) m/s) holds nowhere: "
                f"the set's valid interval is [{lo_v}, {hi_v}] m/s; drop that design "
                "point or change the weights"
            )
    entries[0]["airspeed_lo_mps"] = max(entries[0]["airspeed_lo_mps"], lo_v)
    entries[-1]["airspeed_hi_mps"] = min(entries[-1]["airspeed_hi_mps"], hi_v)
    return cl, (hr.held_range_mps if hr is not None else None)
