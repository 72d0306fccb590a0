"""Flutter-margin prediction from subcritical runs: Zimmerman–Weissenburger and damping trend.

Each run at a subcritical airspeed gives the aeroelastic modes (:mod:`aeroctl.ident_aero`).
Two predictors extrapolate them against the dynamic pressure q = rho U^2 / 2 to the airspeed
where the rig loses stability:

* **Zimmerman–Weissenburger flutter margin** (binary flutter: the two modes that coalesce;
  Zimmerman & Weissenburger, J. Aircraft 1(4), 1964). With the modes' decay rates beta_i and
  damped frequencies omega_i (s = -beta +- i omega),

      F = [(w2^2 - w1^2)/2 + (b2^2 - b1^2)/2]^2 + 4 b1 b2 [(w2^2 + w1^2)/2 + 2((b2 + b1)/2)^2]
          - [((b2 - b1)/(b2 + b1)) (w2^2 - w1^2)/2 + 2((b2 + b1)/2)^2]^2,

  which is zero at flutter and, for a binary section, close to a quadratic in q; it falls
  steadily where the damping of the flutter mode stays flat until just before flutter (the
  rig's "hard" flutter), so it predicts far better than the damping.
* **Damping trend**: the damping ratio of the critical (least damped) mode against q, over
  the three runs nearest the edge (the mode is followed down the speeds by frequency). With the
  controller armed there is no binary pair to speak of (the loop has many more states), so this
  is the predictor of where the controlled rig loses stability (the top of its held range).

Fits are weighted least squares (weights 1/se^2 from the runs' batch-mean intervals) of a
line in q. (The theory's quadratic for F, and any curvature of the damping, is not resolved by
the runs here: fitted to the simulator's 6-13 m/s runs it predicted 14.0-14.8 m/s where the
line predicts 15.2 against the model's 15.33; the quadratic enters the band instead.) The
prediction is the first zero crossing above the highest q flown. Its band is the 2.5-97.5
percentile of the crossing over Monte Carlo redraws of every run's value within its standard
error (runs without an interval get the median relative error of the others), widened to the
crossings of the fit of the other degree and of the leave-one-out fits: the scatter of the
runs alone says nothing about how far the trend may bend beyond the last one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .errors import UserError

N_DRAWS = 2000
DAMPING_TREND_RUNS = 3  # the damping trend fits the runs at the highest q only
MIN_RUNS_TO_STOP = 3  # a prediction from fewer runs is shown, never acted on
Q_SEARCH_FACTOR = 6.0  # look for the crossing up to this many times the highest q flown


def zw_margin(b1: float, w1: float, b2: float, w2: float) -> float:
    """Zimmerman–Weissenburger flutter margin F of two modes (decay rates b, damped freqs w).

    F is positive while the pair is stable and falls to zero at flutter; against dynamic
    pressure it is close to a straight line, which is what :func:`extrapolate` fits.

    Parameters
    ----------
    b1, b2 : float
        Decay rates of the two modes, zeta * omega_n [1/s] (positive: damped).
    w1, w2 : float
        Their damped frequencies [rad/s].

    Returns
    -------
    float
        F [1/s^4]; 0 when the decay rates sum to zero, -inf when their sum is negative.
    """
    bs = b1 + b2
    if bs <= 0:
        return -math.inf if bs < 0 else 0.0
    a = (w2**2 - w1**2) / 2
    return (
        (a + (b2**2 - b1**2) / 2) ** 2
        + 4 * b1 * b2 * ((w2**2 + w1**2) / 2 + 2 * (bs / 2) ** 2)
        - ((b2 - b1) / bs * a + 2 * (bs / 2) ** 2) ** 2
    )


@dataclass
class Point:
    """One run's value of a predictor: at airspeed U (dynamic pressure q), value and its se."""

    airspeed_mps: float
    q_pa: float
    value: float
    se: float | None
    source: str = ""


@dataclass
class Prediction:
    """The extrapolated crossing of one predictor."""

    predictor: str  # "zimmerman-weissenburger" or "damping-trend"
    quantity: str
    points: list
    degree: int | None = None
    coefficients: list | None = None  # highest power first, in q [Pa]
    q_crossing_pa: float | None = None
    speed_mps: float | None = None
    band_mps: list | None = None
    draws_without_crossing: float | None = None
    note: str = ""

    def to_json(self) -> dict:
        return asdict(self)


def _fit(q, v, w, deg):
    """Weighted polynomial fit; returns (coefficients, covariance) (highest power first)."""
    X = np.vander(q, deg + 1)
    Xw = X * w[:, None]
    coef, *_ = np.linalg.lstsq(Xw, v * w, rcond=None)
    n, p = X.shape
    r = (X @ coef - v) * w
    s2 = float(r @ r) / (n - p) if n > p else 1.0
    cov = np.linalg.pinv(Xw.T @ Xw) * max(s2, 1.0)
    return coef, cov


def _crossing(coef, q_hi: float, q_max: float) -> float | None:
    """First q > q_hi where the polynomial reaches zero (from positive values), below q_max."""
    if np.polyval(coef, q_hi) <= 0:
        return q_hi
    r = np.roots(coef)
    r = r[np.abs(r.imag) < 1e-9 * max(1.0, q_hi)].real
    r = np.sort(r[(r > q_hi) & (r <= q_max)])
    return float(r[0]) if r.size else None


def extrapolate(points: list[Point], rho: float, predictor: str, quantity: str, seed: int = 1) -> Prediction:
    """Fit the points against q and predict the airspeed of the zero crossing, with a band.

    A weighted straight line in q (weights 1 / se) gives the crossing; 2000 redraws of the
    values within their standard errors give the 95 % band, widened to a quadratic fit and
    the leave-one-out fits when there are three points or more.

    Parameters
    ----------
    points : list of Point
        One value of the predictor per run.
    rho : float
        Air density [kg/m^3], to turn a dynamic pressure into an airspeed.
    predictor : str
        ``"zimmerman-weissenburger"`` or ``"damping-trend"``, recorded in the result.
    quantity : str
        What the values are, for the report.
    seed : int
        Seed of the redraws (the band is reproducible).

    Returns
    -------
    Prediction
        The fit, the crossing (dynamic pressure and airspeed) and its band, or a note saying why
        there is none (fewer than two points, no crossing below six times the highest q flown).
    """
    pts = sorted(points, key=lambda p: p.q_pa)
    pred = Prediction(predictor, quantity, [asdict(p) for p in pts])
    if len(pts) < 2:
        pred.note = "need runs at two or more airspeeds"
        return pred
    q = np.array([p.q_pa for p in pts])
    v = np.array([p.value for p in pts])
    if np.ptp(q) <= 0:
        pred.note = "all runs at the same airspeed"
        return pred
    rel = [p.se / abs(p.value) for p in pts if p.se and p.value]
    rel_fill = float(np.median(rel)) if rel else 0.05
    se = np.array([p.se if p.se else rel_fill * max(abs(p.value), 1e-12) for p in pts])
    se = np.maximum(se, 1e-9 * max(np.max(np.abs(v)), 1e-12))
    w = 1.0 / se
    deg = 1
    coef, _ = _fit(q, v, w, deg)
    q_hi, q_max = float(q.max()), Q_SEARCH_FACTOR * float(q.max())
    pred.degree, pred.coefficients = deg, [float(c) for c in coef]
    qc = _crossing(coef, q_hi, q_max)
    rng = np.random.default_rng(seed)
    speeds = []
    for _ in range(N_DRAWS):
        vd = v + rng.standard_normal(len(v)) * se
        cd, _ = _fit(q, vd, w, deg)
        qd = _crossing(cd, q_hi, q_max)
        if qd is not None:
            speeds.append(math.sqrt(2 * qd / rho))
    pred.draws_without_crossing = 1.0 - len(speeds) / N_DRAWS
    if qc is None:
        pred.note = f"the fitted trend does not reach zero below {math.sqrt(2 * q_max / rho):.1f} m/s"
    else:
        pred.q_crossing_pa = qc
        pred.speed_mps = math.sqrt(2 * qc / rho)
    if len(speeds) >= 0.5 * N_DRAWS:
        lo, hi = float(np.percentile(speeds, 2.5)), float(np.percentile(speeds, 97.5))
        # the noise alone understates it: widen to the other fit degree and leave-one-out fits
        alt = []
        if len(pts) >= 3:
            alt.append(_fit(q, v, w, 2)[0])
            for j in range(len(pts)):
                keep = np.arange(len(pts)) != j
                if np.ptp(q[keep]) > 0:
                    alt.append(_fit(q[keep], v[keep], w[keep], 1)[0])
        for c in alt:
            qa = _crossing(c, q_hi, q_max)
            if qa is not None:
                ua = math.sqrt(2 * qa / rho)
                lo, hi = min(lo, ua), max(hi, ua)
        pred.band_mps = [lo, hi]
    elif pred.speed_mps is not None:
        pred.note = (
            f"{100 * pred.draws_without_crossing:.0f} % of the redraws do not cross zero: "
            "no band (fly closer, or longer runs)"
        )
    return pred


# ------------------------------------------------------------------------------------- runs
def _track(idents) -> list:
    """The critical mode of every run: the least damped in the fastest run, then in each slower
    run the mode nearest in frequency to it (the branch followed down the speeds)."""
    order = sorted(range(len(idents)), key=lambda i: idents[i].airspeed_mps, reverse=True)
    out = [None] * len(idents)
    ref = None
    for i in order:
        modes = idents[i].modes
        if not modes:
            continue
        m = min(modes, key=lambda m: m.zeta) if ref is None else min(modes, key=lambda m: abs(m.freq_hz - ref.freq_hz))
        out[i] = m
        ref = m
    return out


def _zw_point(ident) -> Point | None:
    """F of the run's two modes and its batch-mean se (from the segments where both appear)."""
    if len(ident.modes) != 2:
        return None
    m1, m2 = sorted(ident.modes, key=lambda m: m.freq_hz)
    F = zw_margin(m1.sigma_1_s, m1.omega_d_rad_s, m2.sigma_1_s, m2.omega_d_rad_s)
    s1 = {int(k): (b, w) for k, b, w in m1.segment_values}
    s2 = {int(k): (b, w) for k, b, w in m2.segment_values}
    both = sorted(set(s1) & set(s2))
    se = None
    if len(both) >= 3:
        Fs = np.array([zw_margin(*s1[k], *s2[k]) for k in both])
        se = float(np.std(Fs, ddof=1) / math.sqrt(len(Fs)))
    return Point(ident.airspeed_mps, ident.dynamic_pressure_pa, F, se, ident.source)


def _zeta_se(m) -> float | None:
    if m.zeta_ci is None or m.segments < 3:
        return None
    from scipy import stats

    return (m.zeta_ci[1] - m.zeta_ci[0]) / (2 * float(stats.t.ppf(0.975, m.segments - 1)))


@dataclass
class MarginResult:
    """Both predictors over a set of runs, and which one is the prediction."""

    closed_loop: bool
    runs: list
    zw: Prediction | None
    damping: Prediction
    primary: str
    speed_mps: float | None
    band_mps: list | None
    critical_modes: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "closed_loop": self.closed_loop,
            "runs": self.runs,
            "zimmerman_weissenburger": self.zw.to_json() if self.zw else None,
            "damping_trend": self.damping.to_json(),
            "primary": self.primary,
            "predicted_speed_mps": self.speed_mps,
            "predicted_band_mps": self.band_mps,
            "critical_modes": self.critical_modes,
            "notes": self.notes,
        }

    def margin_at(self, airspeed_mps: float) -> float | None:
        """Speed margin of the next step: 1 - U / (lower end of the band, else the prediction);
        None before :data:`MIN_RUNS_TO_STOP` runs (two points always make a trend)."""
        if len(self.runs) < MIN_RUNS_TO_STOP:
            return None
        ref = self.band_mps[0] if self.band_mps else self.speed_mps
        return None if ref is None else 1.0 - airspeed_mps / ref


def predict(idents: list, rho: float) -> MarginResult:
    """Flutter (open loop) or loss-of-control (closed loop) speed from identified runs.

    Open loop the Zimmerman-Weissenburger margin of the two modes is the prediction when its
    fit crosses zero, else the damping trend of the critical mode (the least damped mode of
    the fastest run, followed down the speeds by frequency) over the three fastest runs.

    Parameters
    ----------
    idents : list of aeroctl.ident_aero.AeroIdentification
        The runs' identified modes, all open loop or all closed loop.
    rho : float
        Air density [kg/m^3].

    Returns
    -------
    MarginResult
        Both predictors, which one is the prediction, its speed and band, the critical mode
        of each run and notes.
    """
    if not idents:
        raise UserError("margin: no runs")
    loops = {i.closed_loop for i in idents}
    if len(loops) > 1:
        raise UserError(
            "margin: the runs mix open-loop and closed-loop identifications; predict each campaign on its own"
        )
    closed = loops.pop()
    notes = []
    crit = _track(idents)
    dpts = [
        Point(i.airspeed_mps, i.dynamic_pressure_pa, m.zeta, _zeta_se(m), i.source)
        for i, m in zip(idents, crit)
        if m is not None
    ]
    # the damping trend is local: the runs nearest the edge (far below it another mode may be
    # the least damped, and the damping of the critical one need not fall yet)
    dpts = sorted(dpts, key=lambda p: p.q_pa)[-DAMPING_TREND_RUNS:]
    damping = extrapolate(dpts, rho, "damping-trend", "critical mode damping ratio")
    zw = None
    if not closed:
        zpts = [p for p in (_zw_point(i) for i in idents) if p is not None]
        skipped = len(idents) - len(zpts)
        if skipped:
            notes.append(f"{skipped} run(s) without exactly two modes left out of the Zimmerman-Weissenburger fit")
        zw = extrapolate(zpts, rho, "zimmerman-weissenburger", "flutter margin F [1/s^4]")
    primary = zw if (zw is not None and zw.speed_mps is not None) else damping
    runs = [
        {
            "source": i.source,
            "airspeed_mps": i.airspeed_mps,
            "q_pa": i.dynamic_pressure_pa,
            "modes": [
                {"freq_hz": m.freq_hz, "zeta": m.zeta, "freq_ci_hz": m.freq_ci_hz, "zeta_ci": m.zeta_ci}
                for m in i.modes
            ],
        }
        for i in idents
    ]
    cm = [
        {"airspeed_mps": i.airspeed_mps, "freq_hz": m.freq_hz, "zeta": m.zeta}
        for i, m in zip(idents, crit)
        if m is not None
    ]
    return MarginResult(closed, runs, zw, damping, primary.predictor, primary.speed_mps, primary.band_mps, cm, notes)


# ------------------------------------------------------------------------------------- plot
def plot_margin(
    idents: list, res: MarginResult, rho: float, path, title: str = "", refused_mps: float | None = None
) -> None:
    """Flutter-test plot of a campaign's runs and prediction.

    Damping and frequency against airspeed (each mode with its 95 % interval), the predictor
    against dynamic pressure with its fit, the prediction marked (and the campaign's next step
    when it was refused).

    Parameters
    ----------
    idents : list of aeroctl.ident_aero.AeroIdentification
        The runs' identified modes.
    res : MarginResult
        What :func:`predict` made of them.
    rho : float
        Air density [kg/m^3] (the fit is in dynamic pressure, the axes in airspeed).
    path : str or Path
        The PNG to write.
    title : str
        Figure title.
    refused_mps : float or None
        The airspeed the campaign refused to fly next, marked when given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    # modes as branches: sort each run's modes by frequency; branch k = k-th lowest
    nb = max(len(i.modes) for i in idents)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown"]
    U_pred = res.speed_mps
    for k in range(nb):
        U, z, zl, zh, f, fl, fh = [], [], [], [], [], [], []
        for i in idents:
            ms = sorted(i.modes, key=lambda m: m.freq_hz)
            if k < len(ms):
                m = ms[k]
                U.append(i.airspeed_mps)
                z.append(m.zeta)
                f.append(m.freq_hz)
                zl.append(m.zeta - m.zeta_ci[0] if m.zeta_ci else 0)
                zh.append(m.zeta_ci[1] - m.zeta if m.zeta_ci else 0)
                fl.append(m.freq_hz - m.freq_ci_hz[0] if m.freq_ci_hz else 0)
                fh.append(m.freq_ci_hz[1] - m.freq_hz if m.freq_ci_hz else 0)
        c = colours[k % len(colours)]
        ax[0].errorbar(U, z, yerr=[zl, zh], fmt="o-", color=c, capsize=3, label=f"mode {k + 1}")
        ax[1].errorbar(U, f, yerr=[fl, fh], fmt="o-", color=c, capsize=3, label=f"mode {k + 1}")
    d = res.damping
    if d.coefficients is not None:
        Umax = max(U_pred or 0, d.speed_mps or 0, max(i.airspeed_mps for i in idents)) * 1.05
        Us = np.linspace(min(i.airspeed_mps for i in idents), Umax, 200)
        ax[0].plot(
            Us, np.polyval(d.coefficients, 0.5 * rho * Us**2), "k--", lw=1, label="damping trend (critical mode)"
        )
    what = "top of held range" if res.closed_loop else "flutter"
    for a in ax[:2]:
        if d.speed_mps is not None and res.primary != d.predictor:
            a.axvline(
                d.speed_mps, color="tab:gray", ls=":", lw=1.5, label=f"damping-trend prediction {d.speed_mps:.2f} m/s"
            )
        if U_pred is not None:
            a.axvline(U_pred, color="red", lw=1.5, label=f"predicted {what} {U_pred:.2f} m/s")
            if res.band_mps:
                a.axvspan(*res.band_mps, color="red", alpha=0.12, label="band (scatter and fit form)")
        if refused_mps is not None:
            a.axvline(
                refused_mps, color="tab:purple", ls="--", lw=1.2, label=f"next step {refused_mps:g} m/s: not flown"
            )
        a.set_xlabel("airspeed [m/s]")
        a.grid(alpha=0.3)
    ax[0].axhline(0, color="k", lw=0.8)
    ax[0].set_ylabel("damping ratio ζ")
    ax[0].set_title("damping")
    ax[1].set_ylabel("frequency [Hz]")
    ax[1].set_title("frequency")
    ax[0].legend(fontsize=7, loc="best")
    ax[1].legend(fontsize=7, loc="best")
    p = res.zw if res.zw is not None else d
    pts = p.points
    q = np.array([x["q_pa"] for x in pts])
    v = np.array([x["value"] for x in pts])
    e = np.array([1.96 * x["se"] if x["se"] else 0 for x in pts])
    ax[2].errorbar(q, v, yerr=e, fmt="o", color="tab:blue", capsize=3, label="runs (95 %)")
    if p.coefficients is not None:
        qmax = max(float(q.max()), p.q_crossing_pa or 0) * 1.08
        qs = np.linspace(0, qmax, 200)
        ax[2].plot(qs, np.polyval(p.coefficients, qs), "k--", lw=1, label=f"fit (degree {p.degree})")
    if p.q_crossing_pa is not None:
        ax[2].axvline(
            p.q_crossing_pa, color="red", lw=1.5, label=f"zero at q = {p.q_crossing_pa:.1f} Pa ({p.speed_mps:.2f} m/s)"
        )
        if p.band_mps:
            ax[2].axvspan(
                *(0.5 * rho * np.array(p.band_mps) ** 2), color="red", alpha=0.12, label="band (scatter and fit form)"
            )
    ax[2].axhline(0, color="k", lw=0.8)
    ax[2].set_xlabel("dynamic pressure q [Pa]")
    ax[2].set_ylabel("flutter margin F [1/s⁴]" if res.zw is not None else "damping ratio ζ (critical mode)")
    ax[2].set_title("Zimmerman–Weissenburger margin" if res.zw is not None else "damping trend")
    ax[2].legend(fontsize=7, loc="best")
    ax[2].grid(alpha=0.3)
    fig.suptitle(title or ("closed loop: loss of control" if res.closed_loop else "open loop: flutter"))
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
