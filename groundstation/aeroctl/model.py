"""Rig model: load a model file, Theodorsen T-functions, and the Jones state-space model A(U), B(U).

This is the *design model* of the rig (the model file documents its sources). The truth model
(hostsim, C++) and the firmware's observer are separate implementations of the same physics;
tests hold them against each other.

Conventions (Theodorsen, NACA Report 496): h positive down, alpha positive nose up, beta
positive trailing edge down, lift positive up, moment positive nose up. The 12-state vector is
the contract between design, gain files, firmware and simulator::

    X = [h, alpha, beta, h', alpha', beta',
         zeta_h1, zeta_alpha1, zeta_beta1, zeta_h2, zeta_alpha2, zeta_beta2]
    u = beta_com                Y = [h, alpha]

Example
-------
>>> from aeroctl.model import load_model, state_space
>>> rig = load_model("gains/models/nata-1997.toml")          # doctest: +SKIP
>>> A, B, C, D = state_space(rig, 19.06)                      # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError
from .fileio import read_text_file
from .gainset import STATE_NAMES as _CONTRACT_NAMES
from .modelhash import model_doc_sha256

STATE_NAMES_12 = _CONTRACT_NAMES[12]
STATE_NAMES_8 = _CONTRACT_NAMES[8]
OUTPUT_NAMES = ("h", "alpha")
INPUT_NAMES = ("beta_com",)

# The model file schema: section -> key -> (type, check, description of the check).
# Every key is required; unknown keys are refused so a typo never silently falls back.
MAX_MAGNITUDE = 1e6
MIN_MAGNITUDE = 1e-9
_POS = (lambda v: v > 0, "must be > 0")
_NONNEG = (lambda v: v >= 0, "must be >= 0")
_ANY = (lambda v: True, "")
_SCHEMA: dict[str, dict[str, tuple[type, tuple]]] = {
    "meta": {"name": (str, _ANY), "description": (str, _ANY)},
    "geometry": {
        "semichord_m": (float, _POS),
        "span_m": (float, _POS),
        "elastic_axis_a": (float, (lambda v: -1 < v < 1, "must satisfy |a| < 1")),
        "flap_hinge_c": (float, (lambda v: -1 < v < 1, "must satisfy |c| < 1")),
    },
    "air": {"density_kg_m3": (float, _POS)},
    "structure": {
        "plunge_mass_kg": (float, _POS),
        "wing_mass_kg": (float, _POS),
        "cg_aft_of_leading_edge_m": (float, _POS),
        "pitch_inertia_kg_m2": (float, _POS),
        "plunge_stiffness_n_per_m": (float, _POS),
        "plunge_damping_kg_per_s": (float, _NONNEG),
        "pitch_stiffness_nm_per_rad": (float, _POS),
        "pitch_damping_kg_m2_per_s": (float, _NONNEG),
    },
    "cam": {"nonlinear_k0_nm_per_rad": (float, _POS), "nonlinear_poly": (list, _ANY)},
    "friction": {"plunge_coulomb_n": (float, _NONNEG), "pitch_coulomb_nm": (float, _NONNEG)},
    "aero": {"jones_amplitudes": (list, _ANY), "jones_poles": (list, _ANY)},
    "servo": {
        "natural_freq_rad_per_s": (float, _POS),
        "damping_ratio": (float, _POS),
        "travel_deg": (float, (lambda v: 0 < v < 90, "must be in (0, 90)")),
        "rate_limit_rad_per_s": (float, _POS),
        "command_resolution_deg": (float, _POS),
        "pwm_frame_hz": (float, (lambda v: 1 <= v <= 1000, "must be in [1, 1000]")),
        "pulse_neutral_us": (float, (lambda v: 500 <= v <= 2500, "must be in [500, 2500]")),
        "pulse_us_per_deg": (float, (lambda v: v != 0 and abs(v) < 100, "must be nonzero, |v| < 100")),
    },
    "limits": {
        "plunge_travel_m": (float, _POS),
        "pitch_travel_deg": (float, (lambda v: 0 < v < 90, "must be in (0, 90)")),
        "stall_positive_deg": (float, (lambda v: 0 < v < 90, "must be in (0, 90)")),
        "stall_negative_deg": (float, (lambda v: 0 < v < 90, "must be in (0, 90) (a magnitude)")),
    },
    "encoders": {
        "pitch_counts_per_rev": (int, _POS),
        "plunge_m_per_count": (float, _POS),
    },
}


@dataclass(frozen=True)
class RigModel:
    """Physical parameters of the rig, in SI units, as read from a model file.

    Derived quantities (``x_alpha``, ``S_alpha``) are properties so they can never disagree
    with the primary values.
    """

    name: str
    b: float  # semichord [m]
    span: float  # [m]
    a: float  # elastic axis, semichords aft of mid-chord
    c: float  # flap hinge, semichords aft of mid-chord
    rho: float  # [kg/m^3]
    m_T: float  # total plunging mass [kg]
    m_W: float  # pitching wing mass [kg]
    x_cg: float  # wing c.g. aft of leading edge [m]
    I_alpha: float  # [kg m^2]
    k_h: float  # [N/m]
    c_h: float  # [kg/s]
    k_alpha: float  # [N m/rad]
    c_alpha: float  # [kg m^2/s]
    cam_k0: float  # [N m/rad]
    cam_poly: tuple  # dimensionless coefficients of alpha^0..n
    plunge_coulomb_n: float
    pitch_coulomb_nm: float
    jones_A: tuple
    jones_b: tuple
    servo_wn: float  # [rad/s]
    servo_zeta: float
    flap_travel_rad: float
    flap_rate_limit_rad_s: float
    flap_resolution_rad: float
    pwm_frame_hz: float
    pulse_neutral_us: float
    pulse_us_per_deg: float
    plunge_travel_m: float
    pitch_travel_rad: float
    stall_pos_rad: float
    stall_neg_rad: float  # magnitude
    pitch_rad_per_count: float
    plunge_m_per_count: float
    source: str = ""
    content_sha256: str = ""

    @property
    def x_alpha(self) -> float:
        """Wing c.g. aft of the elastic axis, in semichords: (x_cg - b(1+a))/b."""
        return (self.x_cg - self.b * (1.0 + self.a)) / self.b

    @property
    def S_alpha(self) -> float:
        """Static unbalance m_W x_alpha b [kg m]."""
        return self.m_W * self.x_alpha * self.b


def _check_value(path: str, section: str, key: str, value, typ, check):
    where = f"model file {path}: [{section}] {key}"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"{where} must be a number, got {type(value).__name__} {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise UserError(f"{where} is too large a number") from None
        if not math.isfinite(value):
            raise UserError(f"{where} must be finite, got {value!r}")
        # no rig quantity in SI units comes near 1e6 or below 1e-9 (other than 0): anything
        # else is a typo or an attack on the analysis (1e300 overflowed it)
        if abs(value) > MAX_MAGNITUDE or (value != 0.0 and abs(value) < MIN_MAGNITUDE):
            raise UserError(
                f"{where} must be 0 or of magnitude in [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}], got {value!r}"
            )
    elif typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise UserError(f"{where} must be an integer, got {type(value).__name__} {value!r}")
    elif typ is list:
        if not isinstance(value, list) or not value:
            raise UserError(f"{where} must be a non-empty list of numbers, got {value!r}")
        if len(value) > 64:
            raise UserError(f"{where} must have at most 64 numbers, got {len(value)}")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > MAX_MAGNITUDE:
                raise UserError(f"{where} must be a list of finite numbers below {MAX_MAGNITUDE:g}, got element {v!r}")
        value = tuple(float(v) for v in value)
    elif typ is str:
        if not isinstance(value, str):
            raise UserError(f"{where} must be a string, got {type(value).__name__} {value!r}")
    fn, msg = check
    if not fn(value):
        raise UserError(f"{where} {msg}, got {value!r}")
    return value


def parse_model(text: str, source: str = "<text>") -> RigModel:
    """Parse and validate the text of a model file; raise :class:`UserError` naming the key.

    Parameters
    ----------
    text : str
        The TOML text of a rig model file (every key required, units in the key names).
    source : str
        What the text came from, used in error messages and kept in the result.

    Returns
    -------
    RigModel
        The validated parameters, with ``content_sha256`` the rig-model hash of ``text``'s
        values (:mod:`aeroctl.modelhash`: comments and layout are not part of it).
    """
    from .fileio import parse_toml

    raw = parse_toml(text, f"model file {source}")
    for section in raw:
        if section not in _SCHEMA:
            raise UserError(f"model file {source}: unknown section [{section}]")
    v: dict[str, dict] = {}
    for section, keys in _SCHEMA.items():
        tbl = raw.get(section)
        if not isinstance(tbl, dict):
            raise UserError(f"model file {source}: missing section [{section}]")
        for key in tbl:
            if key not in keys:
                raise UserError(f"model file {source}: unknown key [{section}] {key}")
        v[section] = {}
        for key, (typ, check) in keys.items():
            if key not in tbl:
                raise UserError(f"model file {source}: missing key [{section}] {key}")
            v[section][key] = _check_value(source, section, key, tbl[key], typ, check)

    g, s, aero = v["geometry"], v["structure"], v["aero"]
    if not g["flap_hinge_c"] > g["elastic_axis_a"]:
        raise UserError(
            f"model file {source}: [geometry] flap_hinge_c must be aft of the elastic axis "
            f"(c > a), got c={g['flap_hinge_c']} a={g['elastic_axis_a']}"
        )
    if s["wing_mass_kg"] > s["plunge_mass_kg"]:
        raise UserError(
            f"model file {source}: [structure] wing_mass_kg must not exceed plunge_mass_kg "
            f"(the wing plunges too), got {s['wing_mass_kg']} > {s['plunge_mass_kg']}"
        )
    if s["cg_aft_of_leading_edge_m"] >= 2 * g["semichord_m"]:
        raise UserError(
            f"model file {source}: [structure] cg_aft_of_leading_edge_m must lie on the chord "
            f"(< {2 * g['semichord_m']} m), got {s['cg_aft_of_leading_edge_m']}"
        )
    if len(aero["jones_amplitudes"]) != len(aero["jones_poles"]) or len(aero["jones_poles"]) != 2:
        raise UserError(
            f"model file {source}: [aero] jones_amplitudes and jones_poles must both have 2 "
            f"entries (the 12-state model has two lag poles)"
        )
    if any(p <= 0 for p in aero["jones_poles"]):
        raise UserError(f"model file {source}: [aero] jones_poles must all be > 0")
    if not 0 < sum(aero["jones_amplitudes"]) < 1:
        raise UserError(f"model file {source}: [aero] jones_amplitudes must sum to a value in (0, 1)")
    lim = v["limits"]
    deg = math.pi / 180.0
    rig = RigModel(
        name=v["meta"]["name"],
        b=g["semichord_m"],
        span=g["span_m"],
        a=g["elastic_axis_a"],
        c=g["flap_hinge_c"],
        rho=v["air"]["density_kg_m3"],
        m_T=s["plunge_mass_kg"],
        m_W=s["wing_mass_kg"],
        x_cg=s["cg_aft_of_leading_edge_m"],
        I_alpha=s["pitch_inertia_kg_m2"],
        k_h=s["plunge_stiffness_n_per_m"],
        c_h=s["plunge_damping_kg_per_s"],
        k_alpha=s["pitch_stiffness_nm_per_rad"],
        c_alpha=s["pitch_damping_kg_m2_per_s"],
        cam_k0=v["cam"]["nonlinear_k0_nm_per_rad"],
        cam_poly=v["cam"]["nonlinear_poly"],
        plunge_coulomb_n=v["friction"]["plunge_coulomb_n"],
        pitch_coulomb_nm=v["friction"]["pitch_coulomb_nm"],
        jones_A=aero["jones_amplitudes"],
        jones_b=aero["jones_poles"],
        servo_wn=v["servo"]["natural_freq_rad_per_s"],
        servo_zeta=v["servo"]["damping_ratio"],
        flap_travel_rad=v["servo"]["travel_deg"] * deg,
        flap_rate_limit_rad_s=v["servo"]["rate_limit_rad_per_s"],
        flap_resolution_rad=v["servo"]["command_resolution_deg"] * deg,
        pwm_frame_hz=v["servo"]["pwm_frame_hz"],
        pulse_neutral_us=v["servo"]["pulse_neutral_us"],
        pulse_us_per_deg=v["servo"]["pulse_us_per_deg"],
        plunge_travel_m=lim["plunge_travel_m"],
        pitch_travel_rad=lim["pitch_travel_deg"] * deg,
        stall_pos_rad=lim["stall_positive_deg"] * deg,
        stall_neg_rad=lim["stall_negative_deg"] * deg,
        pitch_rad_per_count=2 * math.pi / v["encoders"]["pitch_counts_per_rev"],
        plunge_m_per_count=v["encoders"]["plunge_m_per_count"],
        source=source,
        content_sha256=model_doc_sha256(raw, source),
    )
    if rig.I_alpha < rig.m_W * (rig.x_alpha * rig.b) ** 2:
        raise UserError(
            f"model file {source}: [structure] pitch_inertia_kg_m2 = {rig.I_alpha} is below "
            f"m_W (x_alpha b)^2 = {rig.m_W * (rig.x_alpha * rig.b) ** 2:.6g}, impossible for "
            f"a wing of that mass and c.g."
        )
    return rig


def load_model(path: str | Path) -> RigModel:
    """Read and validate a rig model file; raise :class:`UserError` on any problem.

    Parameters
    ----------
    path : str or Path
        The model file (for example ``gains/models/nata-1997.toml``).

    Returns
    -------
    RigModel
        As :func:`parse_model` returns it, with ``source`` the path.
    """
    return parse_model(read_text_file(path, "model file"), str(Path(path)))


def t_functions(c: float, a: float) -> dict[str, float]:
    """Theodorsen's flap T-functions (NACA Report 496) for hinge c and elastic axis a.

    With mu = arccos c and r = sqrt(1 - c^2).

    Parameters
    ----------
    c : float
        Flap hinge position in semichords aft of mid-chord.
    a : float
        Elastic axis position in semichords aft of mid-chord.

    Returns
    -------
    dict of str to float
        ``"T1"``, ``"T3"``, ``"T4"``, ``"T5"``, ``"T7"``, ``"T8"``, ``"T9"``, ``"T10"``,
        ``"T11"``, ``"T12"``.
    """
    mu = math.acos(c)
    r = math.sqrt(1.0 - c * c)
    T = {
        "T1": -r * (2 + c * c) / 3 + c * mu,
        "T3": -(1 / 8 + c * c) * mu**2 + c * r * mu * (7 + 2 * c * c) / 4 - (1 - c * c) * (5 * c * c + 4) / 8,
        "T4": -mu + c * r,
        "T5": -(1 - c * c) - mu**2 + 2 * c * r * mu,
        "T7": -(1 / 8 + c * c) * mu + c * r * (7 + 2 * c * c) / 8,
        "T8": -r * (2 * c * c + 1) / 3 + c * mu,
        "T10": r + mu,
        "T11": mu * (1 - 2 * c) + r * (2 - c),
        "T12": r * (2 + c) - mu * (2 * c + 1),
    }
    T["T9"] = 0.5 * (r**3 / 3 + a * T["T4"])
    return dict(sorted(T.items(), key=lambda kv: int(kv[0][1:])))


def _second_order_terms(rig: RigModel, U: float):
    """Mass, damping, stiffness matrices of q = [h, alpha, beta], and the circulatory pieces.

    Returns (M, Cd, K, Lc, Mc, qpos, qvel, F): the structural+non-circulatory matrices (with the
    quasi-steady c0*C{Q} part folded in), the circulatory force coefficients of C{Q} in the
    plunge and pitch rows (already moved to the left-hand side), the downwash weights, and
    the input vector.
    """
    b, a, c, rho, sp = rig.b, rig.a, rig.c, rig.rho, rig.span
    T = t_functions(c, a)
    T1, T4, T7, T8, T10, T11 = (T[k] for k in ("T1", "T4", "T7", "T8", "T10", "T11"))
    S = rig.S_alpha
    wn2 = rig.servo_wn**2
    M = np.array([[rig.m_T, S, 0.0], [S, rig.I_alpha, 0.0], [0.0, 0.0, 1.0]])
    Cd = np.diag([rig.c_h, rig.c_alpha, 2 * rig.servo_zeta * rig.servo_wn])
    K = np.diag([rig.k_h, rig.k_alpha, wn2])
    # Non-circulatory lift (moved left: + span*L) and moment (moved left: - span*M_alpha).
    M[0] += sp * rho * b * b * np.array([math.pi, -math.pi * b * a, -T1 * b])
    Cd[0] += sp * rho * b * b * np.array([0.0, math.pi * U, -U * T4])
    M[1] += (
        sp * rho * b * b * np.array([-math.pi * a * b, math.pi * b * b * (1 / 8 + a * a), -(T7 + (c - a) * T1) * b * b])
    )
    Cd[1] += (
        sp * rho * b * b * np.array([0.0, math.pi * (0.5 - a) * U * b, (T1 - T8 - (c - a) * T4 + 0.5 * T11) * U * b])
    )
    K[1] += sp * rho * b * b * np.array([0.0, 0.0, (T4 + T10) * U * U])
    # Circulatory: + span*2 pi rho U b C{Q} in the plunge row, - span*2 pi rho U b^2 (a+1/2) C{Q}
    # in the pitch row; Q = qpos.q + qvel.q' (downwash at three-quarter chord).
    circ = np.array([sp * 2 * math.pi * rho * U * b, -sp * 2 * math.pi * rho * U * b * b * (a + 0.5), 0.0])
    qpos = np.array([0.0, U, U * T10 / math.pi])
    qvel = np.array([1.0, b * (0.5 - a), b * T11 / (2 * math.pi)])
    F = np.array([0.0, 0.0, wn2])
    return M, Cd, K, circ, qpos, qvel, F


def jones_constant(rig: RigModel) -> float:
    """Constant term of Jones' C(s) = 1 - sum A_i s/(s + p_i): C(infinity) = 1 - sum A_i.

    Parameters
    ----------
    rig : RigModel
        The rig (its Jones amplitudes A_i).

    Returns
    -------
    float
        c0 = 1 - sum A_i, so that C(0) = c0 + sum A_i = 1 for any amplitudes.
    """
    return 1.0 - float(sum(rig.jones_A))


def lag_poles(rig: RigModel, U: float) -> np.ndarray:
    """Dimensional Jones lag poles p_i = b_i U / b [1/s].

    Parameters
    ----------
    rig : RigModel
        The rig (semichord b and Jones coefficients b_i).
    U : float
        Airspeed [m/s].

    Returns
    -------
    numpy.ndarray
        The poles p_i [1/s], one per Jones term.
    """
    return np.array(rig.jones_b) * U / rig.b


def state_space(rig: RigModel, airspeed_mps: float, n_states: int = 12):
    """Continuous-time state-space model (A, B, C, D) of the rig at airspeed U.

    ``n_states=12`` is the paper's realisation (one lag filter per coordinate and pole, the
    state-order contract); ``n_states=8`` is the minimal realisation with one lag filter per
    pole acting on the downwash Q itself, which has identical aeroelastic eigenvalues.

    The circulatory load uses Jones' C(s) = c0 + sum_i A_i p_i / (s + p_i) applied to Q, with
    the constant term c0 = 1 - sum_i A_i (:func:`jones_constant`; 0.5 for the committed
    amplitudes 0.165 + 0.335).

    Parameters
    ----------
    rig : RigModel
        The rig.
    airspeed_mps : float
        Airspeed U [m/s].
    n_states : {12, 8}
        The realisation (see above).

    Returns
    -------
    A, B, C, D : numpy.ndarray
        dx/dt = A x + B beta_com, y = C x + D beta_com with y = (h [m], alpha [rad]) and the
        flap command beta_com [rad]; shapes (n, n), (n, 1), (2, n), (2, 1).
    """
    U = float(airspeed_mps)
    if not math.isfinite(U) or U < 0:
        raise UserError(f"airspeed must be finite and >= 0, got {airspeed_mps!r}")
    if n_states not in (8, 12):
        raise UserError(f"n_states must be 8 or 12, got {n_states!r}")
    M, Cd, K, circ, qpos, qvel, F = _second_order_terms(rig, U)
    p = lag_poles(rig, U)
    Aj = np.array(rig.jones_A)
    c0 = jones_constant(rig)
    # Quasi-steady part of C{Q}: c0 Q, and the constant part of each lag: A_i p_i qvel.q.
    Cd = Cd + np.outer(circ, c0 * qvel)
    K = K + np.outer(circ, c0 * qpos + np.sum(Aj * p) * qvel)
    Minv = np.linalg.inv(M)
    nlag = 6 if n_states == 12 else 2
    G = np.zeros((3, nlag))
    if n_states == 12:
        # (1/(s+p_i)) Q = sum_j [ (qpos_j - p_i qvel_j) zeta_ji + qvel_j q_j ]
        for i in range(2):
            for j in range(3):
                G[:, 3 * i + j] = circ * Aj[i] * p[i] * (qpos[j] - p[i] * qvel[j])
    else:
        # w_i' = -p_i w_i + Q with C{Q} = c0 Q + sum_i A_i p_i w_i; no q-proportional part,
        # so undo the A_i p_i qvel.q stiffness term added above for the 12-state form.
        K = K - np.outer(circ, np.sum(Aj * p) * qvel)
        for i in range(2):
            G[:, i] = circ * Aj[i] * p[i]
    n = 6 + nlag
    A = np.zeros((n, n))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 0:3] = -Minv @ K
    A[3:6, 3:6] = -Minv @ Cd
    A[3:6, 6:] = -Minv @ G
    if n_states == 12:
        for i in range(2):
            for j in range(3):
                A[6 + 3 * i + j, j] = 1.0
                A[6 + 3 * i + j, 6 + 3 * i + j] = -p[i]
    else:
        for i in range(2):
            A[6 + i, 0:3] = qpos
            A[6 + i, 3:6] = qvel
            A[6 + i, 6 + i] = -p[i]
    B = np.zeros((n, 1))
    B[3:6, 0] = Minv @ F
    C = np.zeros((2, n))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    D = np.zeros((2, 1))
    return A, B, C, D


def zero_wind_frequencies_hz(rig: RigModel) -> list[float]:
    """Coupled plunge/pitch natural frequencies at zero wind, servo holding beta = 0 [Hz, ascending].

    Includes the aerodynamic added mass (the non-circulatory terms survive at U = 0). These are
    the undamped coupled frequencies sqrt(eig(M^-1 K))/2pi of the 2-DOF (h, alpha) system, which
    equal |lambda|/2pi of the damped eigenvalues.

    Parameters
    ----------
    rig : RigModel
        The rig.

    Returns
    -------
    list of float
        The two frequencies [Hz], ascending.
    """
    M, _, K, *_ = _second_order_terms(rig, 0.0)
    w2 = np.linalg.eigvals(np.linalg.solve(M[:2, :2], K[:2, :2]))
    return sorted(float(math.sqrt(x.real)) / (2 * math.pi) for x in w2)
