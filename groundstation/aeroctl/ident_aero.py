"""Aeroelastic modes at airspeed: frequency and damping, with confidence intervals, from a run.

The method is subspace identification, PO-MOESP (Verhaegen & Verdult, *Filtering and System
Identification*, 2007, ch. 9; the family of N4SID): block Hankel matrices of past inputs and
outputs are the instrument, an RQ factorisation and an SVD give the extended observability
matrix, and the state matrix A follows from its shift structure; the modes are the eigenvalues
of A. Why this and not a single-mode fit: it fits both channels and both coupled modes at once,
works for a broadband excitation through the flap (PRBS, chirp: the input is the firmware's
excitation signal, so with the controller armed it identifies the closed loop from the
excitation, not biased by the feedback) and for a free decay (no input: past outputs alone are
the instrument), and it needs no starting guess. Why written here: the maintained N4SID
package (nfoursid 1.0.2) takes a pandas data frame and computes full SVDs of N x N matrices,
5-25 s per record here against milliseconds with economy factorisations, and python-control
0.10 has ERA from impulse responses only (see the commit that added this module).

Confidence intervals are batch means: the record is cut into ``segments`` equal parts, each is
identified with the same order, its modes are matched to those of the whole record (within
15 % in s), and the 95 % interval is ``t(0.975, M-1) s / sqrt(M)`` over the M segment
estimates, around the whole-record estimate. In an excited record a mode that more than one
segment does not show is dropped (noted): with the controller armed the fit otherwise reports
spurious modes, some with negative damping. A free decay fades, so its later segments may miss
a mode: it is kept, without an interval when fewer than 3 segments show it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal, stats

from .errors import UserError

DEFAULT_ORDER = 8
CLOSED_LOOP_ORDER = 12  # the controlled loop has more states in the band (observer, servo)
CLOSED_LOOP_BAND_HZ = (0.3, 12.0)
DEFAULT_BLOCK_ROWS = 20
DEFAULT_SEGMENTS = 4
DEFAULT_RATE_HZ = 100.0
BAND_HZ = (0.3, 6.0)
MAX_MODE_ZETA = 0.35  # oscillatory modes above this damping are not aeroelastic modes here
MIN_AIRSPEED_MPS = 0.5  # below: "zero wind" (the structural fit applies)


# ----------------------------------------------------------------------------------- the record
@dataclass
class IORecord:
    """Excitation and response of one run at one airspeed.

    ``u`` is the excitation added to the flap command [rad] (all zero for a free decay), ``y``
    the measured plunge [m] and pitch [rad] (encoder values), ``armed`` whether the controller
    was in the loop (a closed-loop identification then), ``gains`` the set's name.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    airspeed_mps: float
    armed: bool
    gains: str
    source: str
    zero_feedback: bool = False

    @property
    def excited(self) -> bool:
        return bool(np.any(np.abs(self.u) > 0))


def _run_columns(run) -> dict:
    return {n: np.ascontiguousarray(run[n], dtype=float) for n in (run.records.dtype.names or ())}


RUN_INFO = "campaign_run.json"  # written by `aeroctl campaign` beside a recorded rig run


def run_info(path: Path) -> dict:
    """The campaign's note on a run folder (airspeed, gain set, excitation), or {}.

    Parameters
    ----------
    path : Path
        A run folder, or a file in one.

    Returns
    -------
    dict
        The folder's ``campaign_run.json`` as written by ``aeroctl campaign``; empty when there is
        none, a :class:`UserError` when it is not a JSON object.
    """
    import json

    f = path / RUN_INFO if path.is_dir() else path.parent / RUN_INFO
    if not f.exists():
        return {}
    try:
        d = json.loads(f.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"{f}: not readable JSON: {exc}") from None
    if not isinstance(d, dict):
        raise UserError(f"{f}: not a JSON object")
    return d


def _recorded_rig_run(p: Path, airspeed_mps: float | None, gains: str | None) -> IORecord:
    """A run folder recorded by ``aeroctl log``: the telemetry carries the flap command
    u_fb + exc, not the excitation alone, so exc = flap_cmd + K x^ with K of the gain-set
    entry for the airspeed (0 for a zero-feedback set)."""
    from .gainset import load_gainset
    from .ops.runlog import load_recorded_run

    info = run_info(p)
    U = airspeed_mps if airspeed_mps is not None else info.get("airspeed_mps")
    if not isinstance(U, (int, float)) or not math.isfinite(U):
        raise UserError(
            f"{p}: a recorded run does not carry its airspeed: give --airspeed "
            f"(or record it with 'aeroctl campaign', which notes it in {RUN_INFO})"
        )
    run = load_recorded_run(p)
    c = _run_columns(run)
    armed = c["safety_state"] == 1
    if not np.any(armed):
        raise UserError(f"{p}: never armed: the firmware excites only while armed")
    idx = np.nonzero(armed)[0]
    c = {k: v[idx[0] : idx[-1] + 1] for k, v in c.items()}
    gfile = gains or info.get("gains")
    if not gfile:
        raise UserError(
            f"{p}: give --gains (the set flown) to separate the excitation from the feedback in the flap command"
        )
    gs = load_gainset(gfile)
    e = gs.entry_for(float(U))
    if e is None:
        raise UserError(f"gain set {gfile} has no entry for {U} m/s")
    K = np.array(e.K)
    xh = np.column_stack([c[f"xhat_{i}"] for i in range(len(K))])
    u = c["flap_cmd_rad"] + xh @ K
    y = np.column_stack([c["y_h_m"], c["y_alpha_rad"]])
    # time from the tick count: the firmware's clock (a host build on a loaded PC runs behind
    # the wall clock that time_us may follow; the dynamics follow the ticks)
    t = (c["tick"] - c["tick"][0]) / gs.tick_hz
    return IORecord(t, u, y, float(U), True, gs.name, str(p), zero_feedback=not np.any(K))


def record_airspeed(path: str | Path) -> float | None:
    """The airspeed a record was taken at, when it says so.

    Parameters
    ----------
    path : str or Path
        A runner run file or folder, a rig run folder, or a CSV.

    Returns
    -------
    float or None
        A runner run's median ``U_mps``, a rig run's campaign note; None for a CSV or an
        unannotated rig run.
    """
    from .runfile import read_run

    p = Path(path)
    if not p.exists() or (p.is_file() and p.suffix == ".csv"):
        return None
    if p.is_dir() and not (p / "run.bin").exists():
        U = run_info(p).get("airspeed_mps")
        return float(U) if isinstance(U, (int, float)) and math.isfinite(U) else None
    run = read_run(p)
    return float(np.median(run["U_mps"])) if run.has("U_mps") else None


def load_io_record(path: str | Path, airspeed_mps: float | None = None, gains: str | None = None) -> IORecord:
    """Read a runner run file (or its folder), or a run folder recorded on the rig by
    ``aeroctl log``, as an :class:`IORecord`.

    The airspeed is the run's ``U_mps`` (its median; a run whose airspeed moves more than
    0.2 m/s is refused: one identification is one operating point) unless given; a rig run
    needs it given, or noted by ``aeroctl campaign``.

    Parameters
    ----------
    path : str or Path
        ``run.bin`` or its folder, or a folder with ``lcm.log`` / ``telemetry.rrd``.
    airspeed_mps : float or None
        The airspeed [m/s], overriding what the record says.
    gains : str or None
        A rig run: the gain-set file flown (default: the campaign note's), whose K separates
        the excitation from the feedback in the recorded flap command.

    Returns
    -------
    IORecord
        Time, measured plunge and pitch, the flap excitation, the airspeed and whether the
        controller was armed.
    """
    from .runfile import read_run

    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such file")
    if p.is_dir() and not (p / "run.bin").exists() and ((p / "lcm.log").exists() or (p / "telemetry.rrd").exists()):
        return _recorded_rig_run(p, airspeed_mps, gains)
    run = read_run(p)
    c = _run_columns(run)
    for n in ("t_s", "y_h_m", "y_alpha_rad"):
        if n not in c:
            raise UserError(f"run file {run.path}: no column {n!r}")
    t = c["t_s"]
    if airspeed_mps is None:
        if "U_mps" not in c:
            raise UserError(f"run file {run.path}: no airspeed column U_mps (give --airspeed)")
        U = c["U_mps"]
        if np.ptp(U) > 0.2:
            raise UserError(
                f"run file {run.path}: the airspeed varies ({U.min():.2f}..{U.max():.2f}"
                " m/s); identification needs one airspeed per run"
            )
        airspeed_mps = float(np.median(U))
    u = c.get("flap_exc_rad", np.zeros_like(t))
    armed = bool(np.any(c["safety_state"] == 1)) if "safety_state" in c else not run.meta.get("open_loop", True)
    if "safety_state" in c and armed:
        # keep the armed part: a trip ends the identification record
        idx = np.nonzero(c["safety_state"] == 1)[0]
        sl = slice(int(idx[0]), int(idx[-1]) + 1)
        t, u = t[sl], u[sl]
        c = {k: v[sl] for k, v in c.items()}
    y = np.column_stack([c["y_h_m"], c["y_alpha_rad"]])
    name = str(run.meta.get("gain_set_name") or "")
    zero = bool(armed and gains_zero_feedback(Path(run.path).parent / "gains.toml"))
    return IORecord(t, u, y, float(airspeed_mps), armed, name, str(run.path), zero_feedback=zero)


def gains_zero_feedback(path: Path) -> bool:
    """Whether a gain-set file has K = 0 in every entry.

    Such a set is the one the runner flew armed only to excite the wing: it flew open loop.

    Parameters
    ----------
    path : Path
        The file (``gains.toml`` in a run folder, a copy of the ordinary file).

    Returns
    -------
    bool
        True when every entry's K is zero; False when there is no such file, it does not load,
        or any gain is non-zero.
    """
    from .gainset import load_gainset

    if not path.is_file():
        return False
    try:
        gs = load_gainset(path)
    except UserError:
        return False
    return all(not np.any(np.asarray(e.K, dtype=float)) for e in gs.entries)


# ------------------------------------------------------------------------------------ PO-MOESP
def _hankel(x: np.ndarray, start: int, rows: int, cols: int) -> np.ndarray:
    """Block Hankel matrix of x (N x d): block row i holds x[start+i : start+i+cols].T."""
    d = x.shape[1]
    H = np.empty((rows * d, cols))
    for i in range(rows):
        H[i * d : (i + 1) * d] = x[start + i : start + i + cols].T
    return H


def _rq_lower(M: np.ndarray) -> np.ndarray:
    """The lower-triangular factor of M = L Q (Q orthonormal rows).

    From the Cholesky factor of the Gram matrix M M' = L L' (the same L up to column signs,
    which do not change the column spaces used below): a small matrix product instead of a
    tall QR, which multithreaded LAPACK makes 10-30x slower on a loaded machine. A QR is
    the fallback when the Gram matrix is numerically singular.
    """
    G = M @ M.T
    try:
        return np.linalg.cholesky(G + 1e-12 * np.trace(G) / len(G) * np.eye(len(G)))
    except np.linalg.LinAlgError:
        return np.linalg.qr(M.T, mode="r").T


def po_moesp(u: np.ndarray | None, y: np.ndarray, order: int, block_rows: int):
    """State matrix A (order x order), C and the singular values, by PO-MOESP.

    The instrument is the past inputs and outputs; the future outputs projected on it
    (orthogonally to the future inputs) span the extended observability matrix.

    Parameters
    ----------
    u : numpy.ndarray or None
        Inputs, N x m (None or m = 0: output only, e.g. a free decay).
    y : numpy.ndarray
        Outputs, N x l.
    order : int
        Model order (states), at most l * block_rows.
    block_rows : int
        Block rows s of the Hankel matrices; N must be well above 2 s + 4 s (l + 1).

    Returns
    -------
    A : numpy.ndarray
        State matrix, order x order (discrete, at the samples' rate).
    C : numpy.ndarray
        Output matrix, l x order.
    sv : numpy.ndarray
        The singular values (their drop suggests the order).
    """
    y = np.atleast_2d(y.T).T
    N, l = y.shape
    s = block_rows
    cols = N - 2 * s + 1
    if cols < 4 * s * (l + 1):
        raise UserError(
            f"record too short for identification: {N} samples at the analysis "
            f"rate, need about {2 * s + 4 * s * (l + 1)}"
        )
    if order > l * s:
        raise UserError(f"model order {order} exceeds the {l * s} that {s} block rows allow")
    Yp, Yf = _hankel(y, 0, s, cols), _hankel(y, s, s, cols)
    if u is not None and u.size and np.any(u):
        u = np.atleast_2d(u.T).T
        Up, Uf = _hankel(u, 0, s, cols), _hankel(u, s, s, cols)
        blocks = [Uf, Up, Yp, Yf]
    else:
        Uf = np.empty((0, cols))
        blocks = [Uf, Yp, Yf]
    M = np.vstack(blocks) / math.sqrt(cols)
    L = _rq_lower(M)
    mu = Uf.shape[0]
    nz = M.shape[0] - mu - l * s
    L32 = L[mu + nz :, mu : mu + nz]
    Us, sv, _ = np.linalg.svd(L32, full_matrices=False)
    Gam = Us[:, :order] * np.sqrt(sv[:order])
    C = Gam[:l]
    A = np.linalg.lstsq(Gam[:-l], Gam[l:], rcond=None)[0]
    return A, C, sv


@dataclass
class Mode:
    """One identified mode; intervals are 95 % (None when too few segments agreed)."""

    freq_hz: float  # undamped natural frequency |s| / 2 pi
    zeta: float  # damping ratio -Re(s) / |s|
    sigma_1_s: float  # decay rate -Re(s)
    omega_d_rad_s: float  # damped frequency Im(s)
    freq_ci_hz: list | None = None
    zeta_ci: list | None = None
    sigma_se: float | None = None
    omega_d_se: float | None = None
    segments: int = 0
    segment_values: list = field(default_factory=list)  # [[segment, sigma, omega_d]]

    def to_json(self) -> dict:
        return asdict(self)


def _modes_of(A: np.ndarray, dt: float, band_hz) -> list[tuple[complex, float]]:
    z = np.linalg.eigvals(A).astype(complex)
    s = np.log(z) / dt
    out = []
    for x in s:
        f = abs(x) / (2 * math.pi)
        if x.imag > 0 and band_hz[0] <= f <= band_hz[1] and -x.real / abs(x) < MAX_MODE_ZETA:
            out.append(x)
    return sorted(out, key=lambda x: abs(x))


def prepare(rec: IORecord, rate_hz: float = DEFAULT_RATE_HZ):
    """Decimate to ``rate_hz`` (FIR anti-alias), remove the means, scale y to mm and degrees
    (both channels of comparable size).

    Parameters
    ----------
    rec : IORecord
        The record.
    rate_hz : float
        Analysis rate [Hz].

    Returns
    -------
    u : numpy.ndarray or None
        The flap excitation in degrees, N x 1; None for an unexcited record.
    y : numpy.ndarray
        Plunge [mm] and pitch [deg], N x 2.
    dt : float
        Sample period after decimation [s].
    """
    dt0 = float(np.median(np.diff(rec.t)))
    q = max(1, int(round(1.0 / (dt0 * rate_hz))))
    y = rec.y / np.array([1e-3, math.radians(1.0)])
    u = rec.u / math.radians(1.0) if rec.excited else None
    if q > 1:
        y = signal.decimate(y, q, axis=0, ftype="fir", zero_phase=True)
        if u is not None:
            u = signal.decimate(u, q, ftype="fir", zero_phase=True)
    y = y - y.mean(axis=0)
    if u is not None:
        u = (u - u.mean())[:, None]
    return u, y, dt0 * q


@dataclass
class AeroIdentification:
    """Result of :func:`identify_aero`."""

    airspeed_mps: float
    dynamic_pressure_pa: float
    closed_loop: bool
    excited: bool
    method: str
    order: int
    block_rows: int
    rate_hz: float
    modes: list
    source: str = ""
    gains: str = ""
    notes: list = field(default_factory=list)

    def critical(self) -> Mode | None:
        """The least damped mode."""
        return min(self.modes, key=lambda m: m.zeta) if self.modes else None

    def to_json(self) -> dict:
        d = asdict(self)
        d["modes"] = [m.to_json() for m in self.modes]
        return d


def _batch_ci(vals: np.ndarray, centre: float):
    M = len(vals)
    se = float(np.std(vals, ddof=1) / math.sqrt(M))
    h = float(stats.t.ppf(0.975, M - 1)) * se
    return [centre - h, centre + h], se


def identify_aero(
    rec: IORecord,
    rho_kg_m3: float,
    order: int | None = None,
    block_rows: int = DEFAULT_BLOCK_ROWS,
    segments: int = DEFAULT_SEGMENTS,
    rate_hz: float = DEFAULT_RATE_HZ,
    band_hz=None,
    n_modes: int | None = None,
) -> AeroIdentification:
    """Frequencies and damping of the aeroelastic modes of one run, with 95 % intervals.

    Parameters
    ----------
    rec : IORecord
        The record (:func:`load_io_record`).
    rho_kg_m3 : float
        Air density (for the dynamic pressure q = rho U^2 / 2).
    order, block_rows : int
        Model order and Hankel block rows of PO-MOESP (at ``rate_hz``); the order defaults to
        8 open loop, 12 closed loop.
    band_hz : (float, float), optional
        Modes reported: 0.3-6 Hz open loop, 0.3-12 Hz closed loop (the controlled rig's
        critical mode moves up to ~6 Hz near the top of its held range).
    segments : int
        Batch-means segments for the intervals (>= 3; 0 or 1: no intervals).
    rate_hz : float
        Analysis rate [Hz] the record is decimated to (10 to 1000).
    n_modes : int, optional
        Keep at most this many modes (the least damped); default all in the band.

    Returns
    -------
    AeroIdentification
        The modes (frequency, damping, intervals), the airspeed, q and whether the loop was
        closed.
    """
    closed = bool(rec.armed and not rec.zero_feedback)
    order = order if order is not None else (CLOSED_LOOP_ORDER if closed else DEFAULT_ORDER)
    band_hz = band_hz if band_hz is not None else (CLOSED_LOOP_BAND_HZ if closed else BAND_HZ)
    for name, v, lo, hi in (("order", order, 2, 40), ("block rows", block_rows, 2, 200), ("segments", segments, 0, 20)):
        if not (isinstance(v, int) and lo <= v <= hi):
            raise UserError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
    if not (math.isfinite(rate_hz) and 10 <= rate_hz <= 1000):
        raise UserError(f"analysis rate must be in [10, 1000] Hz, got {rate_hz}")
    u, y, dt = prepare(rec, rate_hz)
    if np.max(np.ptp(y, axis=0)) < 5 * np.array([0.01, 0.036]).min():
        raise UserError(f"{rec.source}: the response is within a few encoder counts; nothing to identify")
    A, _, _ = po_moesp(u, y, order, block_rows)
    full = _modes_of(A, dt, band_hz)
    notes = []
    if not full:
        raise UserError(
            f"{rec.source}: no lightly damped mode between {band_hz[0]:g} and "
            f"{band_hz[1]:g} Hz found (order {order}); is the wing excited?"
        )
    seg_modes = []
    if segments >= 3:
        n = len(y) // segments
        for k in range(segments):
            sl = slice(k * n, (k + 1) * n)
            try:
                As, _, _ = po_moesp(None if u is None else u[sl], y[sl], order, block_rows)
                seg_modes.append(_modes_of(As, dt, band_hz))
            except UserError:
                seg_modes.append([])
    modes = []
    for x in full:
        vals, which = [], []
        for k, sm in enumerate(seg_modes):
            if not sm:
                continue
            best = min(sm, key=lambda v: abs(v - x) / abs(x))
            if abs(best - x) / abs(x) < 0.15:
                vals.append(best)
                which.append(k)
        m = Mode(
            freq_hz=abs(x) / (2 * math.pi),
            zeta=-x.real / abs(x),
            sigma_1_s=-x.real,
            omega_d_rad_s=x.imag,
            segments=len(vals),
            segment_values=[[k, -v.real, v.imag] for k, v in zip(which, vals)],
        )
        if len(vals) >= 3:
            v = np.array(vals)
            m.freq_ci_hz, _ = _batch_ci(np.abs(v) / (2 * math.pi), m.freq_hz)
            m.zeta_ci, _ = _batch_ci(-v.real / np.abs(v), m.zeta)
            _, m.sigma_se = _batch_ci(-v.real, m.sigma_1_s)
            _, m.omega_d_se = _batch_ci(v.imag, m.omega_d_rad_s)
        if segments >= 3 and len(vals) < segments - 1 and rec.excited:
            # not a mode of the rig: a mode that half the data does not show (noise, the
            # friction's nonlinearity) is dropped, as a stabilisation diagram would
            notes.append(
                f"dropped a mode at {m.freq_hz:.3f} Hz, zeta {m.zeta:.3f}: found in "
                f"only {len(vals)} of {segments} segments"
            )
            continue
        if segments >= 3 and len(vals) < 3:
            notes.append(
                f"mode at {m.freq_hz:.3f} Hz found in only {len(vals)} of {segments} "
                "segments (a free decay fades): no interval"
            )
        modes.append(m)
    if not modes:
        raise UserError(
            f"{rec.source}: no mode between {band_hz[0]:g} and {band_hz[1]:g} Hz is "
            f"consistent across the {segments} segments ({'; '.join(notes)}); excite "
            "longer or harder"
        )
    if n_modes is not None and len(modes) > n_modes:
        modes = sorted(sorted(modes, key=lambda m: m.zeta)[:n_modes], key=lambda m: m.freq_hz)
    what = "forced response to the flap excitation" if rec.excited else "free response (output only)"
    loop = "closed loop (controller armed)" if closed else "open loop"
    method = (
        f"subspace identification PO-MOESP (N4SID family), {what}, {loop}; order {order}, "
        f"{block_rows} block rows at {1 / dt:g} Hz; 95 % intervals from {segments} batch means"
    )
    return AeroIdentification(
        airspeed_mps=rec.airspeed_mps,
        dynamic_pressure_pa=0.5 * rho_kg_m3 * rec.airspeed_mps**2,
        closed_loop=closed,
        excited=rec.excited,
        method=method,
        order=order,
        block_rows=block_rows,
        rate_hz=1 / dt,
        modes=modes,
        source=rec.source,
        gains=rec.gains,
        notes=notes,
    )
