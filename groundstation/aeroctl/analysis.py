"""Scenario verdicts from a recorded run: decayed, decaying, lco, diverged, stuck or tripped.

Definitions (including the verdicts near flutter), on the plant's true h and alpha:

- ``settling_time_s``: the time after which |h| and |alpha| both stay below 5 % of their
  largest value in the run; ``None`` if they never do.
- ``growth_per_s``: the exponential rate of the motion's envelope over the second half of the
  run (least-squares slope of log envelope peaks, windows of about one period); > 0 grows.
- ``tripped``: the firmware's safety machine latched a fault; the reason code is reported.
- ``diverged``: a hard stop or stall was reached, or the envelope grows: by more than 5 % over
  the second half, or at all where no nonlinearity can hold a steady amplitude (a linear loop
  near flutter grows slowly; it is not a limit cycle).
- ``decayed``: settled before the end of the run.
- ``stuck``: the wing stopped moving (the last quarter's peak-to-peak motion within two encoder
  counts on both axes) away from centre (not settled): held off centre by friction.
- ``lco``: a steady envelope (within ±5 % over the second half, ±10 % over the last quarter)
  above encoder resolution, **only** where a nonlinearity can hold one: the nonlinear cam, hard
  stops, or the servo at its rate or travel limit during the last quarter. The same envelope in
  a linear run is ``diverged`` or ``decaying`` by the sign of its growth.
- ``decaying``: the envelope is shrinking when the run ends, not yet settled: a longer run
  would say ``decayed``.
- ``dominant_freq_hz``: the spectral peak of alpha over the last half of the run.
"""

from __future__ import annotations

import math

import numpy as np

from .runfile import Run


def settling_time(t: np.ndarray, h: np.ndarray, alpha: np.ndarray, frac: float = 0.05):
    """First time after which |h| < frac max|h| and |alpha| < frac max|alpha| for good.

    Parameters
    ----------
    t : numpy.ndarray
        Time [s].
    h, alpha : numpy.ndarray
        Plunge [m] and pitch [rad] at ``t``.
    frac : float
        Fraction of each signal's peak that counts as settled.

    Returns
    -------
    float or None
        The settling time [s]; None when the run never settles.
    """
    ah, aa = np.abs(h), np.abs(alpha)
    mh, ma = ah.max(initial=0.0), aa.max(initial=0.0)
    outside = (ah >= frac * mh) & (mh > 0) | (aa >= frac * ma) & (ma > 0)
    idx = np.flatnonzero(outside)
    if len(idx) == 0:
        return float(t[0]) if len(t) else None
    last = idx[-1]
    if last + 1 >= len(t):
        return None
    return float(t[last + 1])


def window_peaks(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Peak |x - mean| in consecutive windows of ``window_s`` seconds (envelope samples).

    Parameters
    ----------
    t : numpy.ndarray
        Time [s], evenly spaced.
    x : numpy.ndarray
        The signal at ``t``.
    window_s : float
        Window length [s].

    Returns
    -------
    numpy.ndarray
        One peak per whole window (one for the whole run if it is shorter than a window).
    """
    if len(t) < 2:
        return np.array([])
    dt = float(np.median(np.diff(t)))
    n = max(2, int(round(window_s / dt)))
    k = len(x) // n
    if k == 0:
        return np.array([float(np.max(np.abs(x - np.mean(x))))])
    seg = x[len(x) - k * n :].reshape(k, n)
    return np.max(np.abs(seg - seg.mean(axis=1, keepdims=True)), axis=1)


def dominant_frequency(t: np.ndarray, x: np.ndarray) -> float | None:
    """Spectral peak of x over the last half of the run [Hz] (Hann window, zero-padded FFT).

    Parameters
    ----------
    t : numpy.ndarray
        Time [s], evenly spaced.
    x : numpy.ndarray
        The signal at ``t`` (e.g. pitch [rad]); only its last half is analysed.

    Returns
    -------
    float or None
        The frequency of the peak [Hz], interpolated between bins; None for a run too short
        or a signal without motion.
    """
    half = x[len(x) // 2 :]
    if len(half) < 16:
        return None
    dt = float(np.median(np.diff(t)))
    y = (half - half.mean()) * np.hanning(len(half))
    if not np.any(y):
        return None
    nfft = 1 << int(math.ceil(math.log2(len(y) * 8)))
    spec = np.abs(np.fft.rfft(y, nfft))
    f = np.fft.rfftfreq(nfft, dt)
    spec[0] = 0.0
    k = int(np.argmax(spec))
    if 0 < k < len(spec) - 1:  # parabolic interpolation of the peak bin
        a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
        denom = a - 2 * b + c
        off = 0.5 * (a - c) / denom if denom != 0 else 0.0
        return float((k + off) * (f[1] - f[0]))
    return float(f[k])


def classify(
    run: Run, h_res_m: float = 1e-5, alpha_res_rad: float = 2 * math.pi / 10000, trip_names: dict | None = None
) -> dict:
    """Verdict and figures of a run, as the stable ``aeroctl sim --json`` keys.

    Parameters
    ----------
    run : Run
        A run file's columns (``t_s``, ``h_m``, ``alpha_rad``, safety state and trip reason).
    h_res_m, alpha_res_rad : float
        Encoder resolution in plunge [m] and pitch [rad]: motion below it counts as none.
    trip_names : dict or None
        Trip reason code to name, for the ``tripped`` entry.

    Returns
    -------
    dict
        ``verdict`` (decayed, diverged, limit cycle, tripped, ...), settling time, peaks,
        frequency and the other keys of ``aeroctl sim --json``.
    """
    t = np.asarray(run["t_s"], dtype=float)
    h = np.asarray(run["h_m"], dtype=float)
    al = np.asarray(run["alpha_rad"], dtype=float)
    flap = np.asarray(run["flap_applied_rad"], dtype=float) if run.has("flap_applied_rad") else None
    out: dict = {
        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "settling_time_s": settling_time(t, h, al),
        "max_abs_h_m": float(np.max(np.abs(h))) if len(h) else 0.0,
        "max_abs_alpha_deg": math.degrees(float(np.max(np.abs(al)))) if len(al) else 0.0,
        "max_abs_flap_deg": math.degrees(float(np.max(np.abs(flap)))) if flap is not None and len(flap) else 0.0,
        "dominant_freq_hz": dominant_frequency(t, al),
    }
    # Envelope over windows of about one period of the dominant motion (at least 0.25 s).
    f = out["dominant_freq_hz"] or 2.0
    win = max(0.25, 1.0 / max(f, 0.1))
    quarter = len(t) - len(t) // 4
    env_a = window_peaks(t[quarter:], al[quarter:], win)
    env_h = window_peaks(t[quarter:], h[quarter:], win)
    out["final_amplitude_h_m"] = float(env_h[-1]) if len(env_h) else 0.0
    out["final_amplitude_alpha_deg"] = math.degrees(float(env_a[-1])) if len(env_a) else 0.0

    tripped = None
    if run.has("safety_state") and run.has("trip_reason"):
        faults = np.flatnonzero(run["safety_state"] == run.meta.get("fault_state_code", 2))
        if len(faults):
            code = int(run["trip_reason"][faults[0]])
            names = trip_names or run.meta.get("trip_reasons") or {}
            tripped = {
                "reason_code": code,
                "reason": names.get(str(code), names.get(code, f"code {code}")),
                "time_s": float(t[faults[0]]),
            }
    # armed at some point of the run (safety.h: SAFETY_ARMED = 1, the fault state's code - 1)
    armed_code = run.meta.get("fault_state_code", 2) - 1
    out["armed"] = bool(run.has("safety_state") and np.any(run["safety_state"] == armed_code))
    stop = bool(run.has("stop") and np.any(run["stop"]))
    stall = bool(run.has("stall") and np.any(run["stall"]))

    # Growth: the exponential rate of the envelope over the second half (in counts, windows
    # whose peak is above two counts; the larger motion of the two axes decides). An axis whose
    # motion at the end is below 5 counts or 5 % of its largest (settled: the few counts of
    # encoder and servo quantisation that wander on, 3-7 counts peak to peak at 38-40 m/s with
    # the servo-aware schedule, without growing over 15 s) is not judged.
    half = len(t) // 2
    rates = []
    for x, res in ((al, alpha_res_rad), (h, h_res_m)):
        env = window_peaks(t[half:], x[half:] / res, win)
        keep = env > 2.0
        peak = float(np.max(np.abs(x))) / res if len(x) else 0.0
        if len(env) and env[-1] < max(5.0, 0.05 * peak):
            continue
        if np.count_nonzero(keep) >= 3:
            k = np.flatnonzero(keep)
            slope = float(np.polyfit(k * win, np.log(env[k]), 1)[0])
            rates.append((float(np.max(env)), slope))
    rate = max(rates)[1] if rates else 0.0
    span = 0.5 * out["duration_s"]
    ratio = math.exp(rate * span)
    out["growth_per_s"] = rate
    fl = np.asarray(run["plant_flags"], dtype=np.int64) if run.has("plant_flags") else None
    q4 = slice(quarter, None)
    servo_limited = bool(fl is not None and np.any(fl[q4] & ((1 << 3) | (1 << 4))))
    cam_nl = run.meta.get("cam") == "nonlinear"
    can_hold_lco = cam_nl or servo_limited or (run.meta.get("hard_stops", True) and stop)
    out["lco_possible"] = bool(can_hold_lco)
    steady = False
    for env, res in ((env_a, alpha_res_rad), (env_h, h_res_m)):
        if len(env) >= 2 and np.mean(env) > 2 * res:
            m = float(np.mean(env))
            if np.all(np.abs(env - m) <= 0.1 * m):
                steady = True
    steady = steady and abs(ratio - 1.0) <= 0.05
    # any growth is divergence, except a steady envelope a nonlinearity can hold (an lco)
    growing = bool(rates) and (ratio > 1.05 or (ratio > 1.0 and not (steady and can_hold_lco)))
    settled = out["settling_time_s"] is not None and out["settling_time_s"] < t[-1]
    motionless = len(t) > 8 and np.ptp(h[q4]) <= 2 * h_res_m and np.ptp(al[q4]) <= 2 * alpha_res_rad

    if tripped:
        verdict = "tripped"
    elif stop or stall or growing:
        verdict = "diverged"
    elif settled:
        verdict = "decayed"
    elif motionless:
        verdict = "stuck"
    elif steady and can_hold_lco:
        verdict = "lco"
    else:
        verdict = "decaying"
    out["verdict"] = verdict
    out["tripped"] = tripped
    out["stall_reached"] = stall
    out["stop_reached"] = stop
    return out
