"""Benchmarks of issue 9: prints one table and writes build/bench/results.json.

The machine is shared and noisy, so every figure is a ratio measured in this run against a
peer or a physical bound, and every timing is the median of several repetitions. Times of
child processes are their CPU time (user + system, from wait4) unless a name says wall.

usage: python bench/bench.py [--quick] [--out build/bench/results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "groundstation"))
BUILD = REPO / "build"
RUNNER = BUILD / "host" / "aeroctl-sim"
COST_HOST = BUILD / "bench" / "cost_host"
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
# The paper's weights saturate the servo rate from a 10 mm release (the closed loop trips): the
# benchmark closed loop is the same single point at 19.06 m/s with plunge normalised by 0.02 m,
# which holds it (gains/sets/u19p06-h20.toml, written by aeroctl design).
GAINS = REPO / "gains" / "sets" / "u19p06-h20.toml"
TICK_COST = REPO / "tests" / "firmware" / "board" / "stm32f4" / "tick_cost.json"
PAPER = dict(speed=19.06, ic="0.01,0", cam="nonlinear", duration=10.0)


def med(xs):
    return float(statistics.median(xs))


def run_child(argv):
    """Run a child to completion; return (wall s, cpu s)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode(errors="replace")
    p.stderr.close()
    if p.returncode != 0:
        raise SystemExit(f"bench: {' '.join(map(str, argv[:3]))} failed: {err.strip()[-200:]}")
    return wall, ru.ru_utime + ru.ru_stime


_RIG = {}


def rig_file(tmp):
    """The firmware's rig parameters from the model file (the runner's --rig), when the runner
    takes one; None for a runner without the flag."""
    if "txt" not in _RIG:
        helptext = subprocess.run([str(RUNNER), "--help"], capture_output=True, text=True).stdout
        _RIG["txt"] = None
        if "--rig" in helptext:
            from aeroctl.rigcodegen import write_rig_files
            _RIG["txt"] = str(write_rig_files(str(MODEL), Path(tmp) / "rig")[1])
    return _RIG["txt"]


def runner_argv(out, gains_bin, duration, speed=PAPER["speed"], substeps=4, model=MODEL,
                ic=PAPER["ic"], cam=PAPER["cam"], extra=()):
    # The rig text carries only firmware-side constants (servo calibration, encoder scales),
    # which the Monte-Carlo model edits leave alone, so one file serves every run.
    rig = _RIG.get("txt")
    a = [str(RUNNER), "--model", str(model)] + (["--rig", rig] if rig else [])
    a += ["--out", str(out), "--duration", repr(duration),
         "--speed", repr(speed), "--ic", ic, "--cam", cam, "--substeps", str(substeps)]
    a += ["--gains", str(gains_bin)] if gains_bin else ["--open-loop"]
    return a + list(extra)


# ---------------------------------------------------------------------- 1. simulation speed
_GAINSET = {}


def paper_gainset(tmp):
    """The benchmark's closed loop: the committed single-point gain set at 19.06 m/s."""
    from aeroctl.gainset import load_gainset
    gs = load_gainset(GAINS)
    _GAINSET["gs"] = gs
    return gs


def closed_loop_arrays():
    from aeroctl.closedloop import entry_arrays
    return entry_arrays(_GAINSET["gs"].entry_for(PAPER["speed"]))


def numpy_loop(seconds, ctl, rig):
    """The paper closed loop as a numpy user writes it: per 1 kHz tick, 4 RK4 sub-steps of the
    nonlinear plant (cam), servo clamp/rate/quantisation, encoder quantisation, observer and
    feedback. Returns the final state (so the work cannot be skipped)."""
    from aeroctl.model import state_space
    A, B, _, _ = state_space(rig, PAPER["speed"])
    dt, ns = 1e-3, 4
    h = dt / ns
    poly = np.array(rig.cam_poly) * rig.cam_k0
    col = -np.linalg.solve(  # how a pitch-moment perturbation enters the accelerations
        np.array([[rig.m_T, rig.S_alpha], [rig.S_alpha, rig.I_alpha]]), np.array([0.0, 1.0]))
    Phi, Gam, L, C, K = ctl["Phi"], ctl["Gamma"][:, 0], ctl["L"], ctl["C"], ctl["K"][0]

    def f(x, u):
        dx = A @ x + B[:, 0] * u
        a = x[1]
        dm = np.polyval(poly[::-1], a) * a - rig.k_alpha * a  # cam minus the linear spring
        dx[3] += col[0] * dm
        dx[4] += col[1] * dm
        return dx

    x = np.zeros(12)
    x[0] = 0.01
    xh = np.zeros(len(Gam))
    beta_cmd = 0.0
    res = np.array([rig.plunge_m_per_count, rig.pitch_rad_per_count])
    for _ in range(int(round(seconds / dt))):
        y = np.round(x[:2] / res) * res
        u = float(-K @ xh)
        u = min(max(u, -rig.flap_travel_rad), rig.flap_travel_rad)
        du = rig.flap_rate_limit_rad_s * dt
        u = beta_cmd + min(max(u - beta_cmd, -du), du)
        u = round(u / rig.flap_resolution_rad) * rig.flap_resolution_rad
        beta_cmd = u
        xh = Phi @ xh + Gam * u + L @ (y - C @ xh)
        for _ in range(ns):
            k1 = f(x, u)
            k2 = f(x + 0.5 * h * k1, u)
            k3 = f(x + 0.5 * h * k2, u)
            k4 = f(x + h * k3, u)
            x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def control_linear(seconds, ctl, rig):
    """python-control forced_response of the linearised discrete closed loop (plant ZOH at
    1 kHz + observer + u = -K x^), 24 states, from the same initial plunge."""
    import control
    from aeroctl.closedloop import discretize_zoh
    from aeroctl.model import state_space
    A, B, C, _ = state_space(rig, PAPER["speed"])
    Pp, Gp = discretize_zoh(A, B, 1e-3)
    Phi, Gam, L, Cc, K = ctl["Phi"], ctl["Gamma"], ctl["L"], ctl["C"], ctl["K"]
    n = A.shape[0]
    top = np.hstack([Pp, -Gp @ K])
    bot = np.hstack([L @ C, Phi - Gam @ K - L @ Cc])
    sys_cl = control.ss(np.vstack([top, bot]), np.zeros((2 * n, 1)), np.eye(2 * n)[:2], 0, 1e-3)
    T = np.arange(int(round(seconds / 1e-3)) + 1) * 1e-3
    x0 = np.zeros(2 * n)
    x0[0] = 0.01
    return control.forced_response(sys_cl, T, 0.0, X0=x0).outputs


def bench_sim_speed(tmp, gains_bin, reps, quick):
    from aeroctl.model import load_model
    rig = load_model(MODEL)
    ctl = closed_loop_arrays()
    d = PAPER["duration"]
    r = [run_child(runner_argv(tmp / "paper", gains_bin, d)) for _ in range(reps)]
    runner_wall, runner_cpu = med([w for w, _ in r]), med([c for _, c in r])
    np_s = 0.2 if quick else 1.0
    tn = []
    for _ in range(max(3, reps // 2)):
        t0 = time.process_time()
        numpy_loop(np_s, ctl, rig)
        tn.append((time.process_time() - t0) / np_s)
    tc = []
    for _ in range(reps):
        t0 = time.process_time()
        control_linear(d, ctl, rig)
        tc.append((time.process_time() - t0) / d)
    numpy_cpu_per_s, ctl_cpu_per_s = med(tn), med(tc)
    # Sub-step scaling on the runner itself (closed loop), and the plant/observer micro costs.
    sub = {}
    for ns in (1, 2, 4, 8, 16):
        sub[ns] = med([run_child(runner_argv(tmp / f"ss{ns}", gains_bin, d, substeps=ns))[1]
                       for _ in range(max(3, reps // 2))]) / d
    # Fixed cost of one runner process: exec, dynamic linking, model/gain/rig parsing, gain
    # upload and the shortest pre-roll (200 ticks) with a 1-tick run.
    startup = med([run_child(runner_argv(tmp / "start", gains_bin, 0.001,
                                         extra=["--preroll", "0.2"]))[1] for _ in range(reps)])
    micro = json.loads(subprocess.run([str(COST_HOST), str(MODEL), str(reps)], check=True,
                                      capture_output=True, text=True).stdout)
    # Where a runner tick goes: plant (4 sub-steps), observer+feedback, the rest (firmware
    # tick bookkeeping, run-file record, process start).
    plant_ns = micro["plant_step_ns"]["4"]
    obs_ns = micro["obs_feedback_ns"]["12"]
    tick_ns = runner_cpu / (d * 1000) * 1e9
    slope = np.polyfit(list(sub), [v * 1e9 / 1000 for v in sub.values()], 1)
    return {
        "scenario": "paper: 19.06 m/s, 0.01 m plunge release, nonlinear cam, Coulomb friction "
                    "on, servo limits and 50 Hz frames, quantised encoders, 1 kHz tick, 4 RK4 "
                    "sub-steps, 10 s, closed loop with " + str(GAINS.relative_to(REPO)),
        "runner_cpu_s": runner_cpu, "runner_wall_s": runner_wall,
        "runner_rtf_cpu": d / runner_cpu, "runner_rtf_wall": d / runner_wall,
        "numpy_loop_rtf": 1.0 / numpy_cpu_per_s,
        "control_forced_response_rtf": 1.0 / ctl_cpu_per_s,
        "ratio_runner_over_numpy": numpy_cpu_per_s * d / runner_cpu,
        "ratio_runner_over_control": ctl_cpu_per_s * d / runner_cpu,
        "targets": {"runner_rtf": 2000, "ratio_runner_over_numpy": 300},
        "runner_cpu_per_tick_ns_vs_substeps": {str(k): v * 1e6 for k, v in sub.items()},
        "runner_cost_per_substep_ns": float(slope[0]),
        "runner_cost_fixed_per_tick_ns": float(slope[1]),
        "runner_startup_cpu_s": startup,
        "runner_startup_share_of_10s_run": startup / runner_cpu,
        "runner_rtf_cpu_without_startup": d / max(runner_cpu - startup, 1e-9),
        "plant_step_ns_vs_substeps": micro["plant_step_ns"],
        "obs_feedback_ns_vs_states": micro["obs_feedback_ns"],
        "obs_cost_ratio_16_over_8": micro["obs_feedback_ns"]["16"] / micro["obs_feedback_ns"]["8"],
        "obs_cost_ratio_12_over_8": micro["obs_feedback_ns"]["12"] / micro["obs_feedback_ns"]["8"],
        "tick_breakdown_fraction": {"plant_4_substeps": plant_ns / tick_ns,
                                    "observer_feedback": obs_ns / tick_ns,
                                    "rest": 1 - (plant_ns + obs_ns) / tick_ns},
    }


# ---------------------------------------------------------------------------- 2. sweeps
def _growth(run_dir):
    """Open-loop growth: log of the late/early peak |h| ratio (> 0 unstable)."""
    from aeroctl.runfile import read_run
    r = read_run(Path(run_dir) / "run.bin")
    h = np.asarray(r["h_m"])
    n = len(h) // 4
    return math.log(max(np.max(np.abs(h[-n:])), 1e-12) / max(np.max(np.abs(h[:n])), 1e-12))


def _flutter_eval(args):
    u, out = args
    run_child(runner_argv(out, None, 6.0, speed=u, cam="linear", ic="0.001,0",
                          extra=["--friction", "none", "--no-stops"]))
    return _growth(out)


def flutter_search(tmp, workers, tol=0.02):
    """Bracket the open-loop flutter speed of the simulated rig by parallel bisection: each
    round evaluates `workers` interior points (so both cores work)."""
    lo, hi, runs = 10.0, 20.0, 0
    with ProcessPoolExecutor(workers) as ex:
        while hi - lo > tol:
            us = [float(u) for u in np.linspace(lo, hi, workers + 2)[1:-1]]
            g = list(ex.map(_flutter_eval, [(u, tmp / f"fl{workers}_{i}") for i, u in enumerate(us)]))
            runs += len(us)
            pts = [lo] + us + [hi]
            gs = [-1.0] + g + [1.0]
            for i in range(len(pts) - 1):
                if gs[i] <= 0 < gs[i + 1]:
                    lo, hi = pts[i], pts[i + 1]
                    break
    return 0.5 * (lo + hi), runs


def _mc_eval(args):
    i, out, gains_bin, params = args
    text = MODEL.read_text()
    for key, v in params.items():
        if key.startswith("_"):
            continue
        text = re.sub(rf"^{key}\s*=.*$", f"{key} = {v!r}", text, count=1, flags=re.M)
    model = Path(out).with_suffix(".toml")
    Path(out).mkdir(parents=True, exist_ok=True)
    model.write_text(text)
    n = params["_noise"]
    run_child(runner_argv(out, gains_bin, 5.0, model=model,
                          extra=["--noise", f"{n!r},{n!r}", "--seed", str(i + 1)]))
    from aeroctl.analysis import classify
    from aeroctl.runfile import read_run
    return classify(read_run(Path(out) / "run.bin")).get("verdict", "?")


def monte_carlo(tmp, gains_bin, n_runs, workers, seed=9):
    from aeroctl.model import load_model
    rig = load_model(MODEL)
    rng = np.random.default_rng(seed)
    base = {"pitch_inertia_kg_m2": rig.I_alpha, "pitch_stiffness_nm_per_rad": rig.k_alpha,
            "plunge_damping_kg_per_s": rig.c_h, "pitch_damping_kg_m2_per_s": rig.c_alpha}
    jobs = []
    for i in range(n_runs):
        p = {k: float(v * rng.uniform(0.9, 1.1)) for k, v in base.items()}
        p["_noise"] = float(rng.uniform(0.0, 1.0))  # encoder noise std [counts]
        jobs.append((i, str(tmp / f"mc{workers}_{i}"), str(gains_bin), p))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as ex:
        verdicts = list(ex.map(_mc_eval, jobs))
    wall = time.perf_counter() - t0
    return wall, verdicts


def bench_sweeps(tmp, gains_bin, quick):
    from aeroctl.flutter import sweep
    from aeroctl.model import load_model
    out = {}
    t0 = time.perf_counter()
    u_f, runs = flutter_search(tmp, 2)
    w2 = time.perf_counter() - t0
    lin = sweep(load_model(MODEL)).flutter_speed_mps
    out["flutter_search"] = {"speed_mps": u_f, "linear_model_speed_mps": lin,
                             "runs": runs, "wall_s": w2, "runs_per_s_wall": runs / w2,
                             "run": "6 s open loop, linear cam, no friction/stops"}
    n = 40 if quick else 200
    w1, _ = monte_carlo(tmp, gains_bin, max(10, n // 10), 1)
    w2, verdicts = monte_carlo(tmp, gains_bin, n, 2)
    rps1, rps2 = max(10, n // 10) / w1, n / w2
    counts = {v: verdicts.count(v) for v in sorted(set(verdicts))}
    out["monte_carlo"] = {"runs": n, "wall_s": w2, "runs_per_s_wall_2_workers": rps2,
                          "runs_per_s_wall_1_worker": rps1, "speedup_2_over_1": rps2 / rps1,
                          "verdicts": counts,
                          "run": "5 s closed loop at 19.06 m/s, ±10 % on I_alpha, k_alpha, "
                                 "c_h, c_alpha, encoder noise 0..1 count"}
    return out


# ------------------------------------------------------------------------- 3. tick cost
def bench_tick_cost():
    n, m = 12, 2
    macs = {"Phi_xhat": n * n, "Gamma_u": n, "C_xhat": m * n, "L_e": n * m, "K_xhat": n}
    total = sum(macs.values())
    floor = 2 * total  # one MAC and one coefficient load each (x^ and e stay in registers)
    d = {"mac_count": macs, "mac_total": total, "floor_instructions": floor,
         "floor_rule": "1 instruction per multiply-accumulate + 1 load per matrix coefficient"}
    if TICK_COST.exists():
        try:
            tc = json.loads(TICK_COST.read_text())
        except ValueError:
            d["status"] = f"pending: {TICK_COST.relative_to(REPO)} is not JSON"
            return d
        d["source"] = str(TICK_COST.relative_to(REPO))
        d["how_measured"] = tc.get("how", "")
        # {"builds": {"float": {"armed_median": N, "disarmed_median": N, ...}, "fixed": ...}}
        for build, b in (tc.get("builds") or {}).items():
            if not isinstance(b, dict) or not isinstance(b.get("armed_median"), (int, float)):
                continue
            d.setdefault("instructions_per_tick", {})[build] = {
                k: b[k] for k in ("armed_median", "armed_min", "armed_max", "disarmed_median")
                if isinstance(b.get(k), (int, float))}
            d.setdefault("ratio_over_floor", {})[build] = b["armed_median"] / floor
        d["status"] = "measured" if "ratio_over_floor" in d else "measured (no builds.*.armed_median)"
    else:
        d["status"] = "pending: tests/firmware/board/stm32f4/tick_cost.json not there (make tick-cost)"
    return d


# --------------------------------------------------------------------- 4. link and logging
def bench_link(reps):
    from aeroctl.link.channels import load_channels
    from aeroctl.link.framing import FrameDecoder, encode_frame
    from aeroctl.link.messages import new_message
    table = load_channels()
    ch = table.by_type["telemetry_t"]
    msg = new_message("telemetry_t")
    payload = len(msg.encode())
    frame = encode_frame(ch, msg)
    wire = len(frame)
    baud_bytes = 921600 / 10  # 8N1: 10 bit times per byte
    n = 2000
    enc, dec = [], []
    for _ in range(reps):
        t0 = time.process_time()
        for _ in range(n):
            encode_frame(ch, msg)
        enc.append(n / (time.process_time() - t0))
        stream = frame * n
        d = FrameDecoder(rx_direction=ch.direction)
        t0 = time.process_time()
        got = d.feed(stream)
        dec.append(n / (time.process_time() - t0))
    max_rate = baud_bytes / wire
    out = {"telemetry_payload_bytes": payload, "telemetry_wire_bytes": wire,
           "overhead_ratio_wire_over_payload": wire / payload,
           "max_telemetry_hz_921600": max_rate,
           "encode_frames_per_s": med(enc), "decode_frames_per_s": med(dec),
           "decoded_ok": len(got) == n,
           "ratio_decode_over_link_rate": med(dec) / max_rate}
    # rerun: batched columns vs one log call per sample.
    try:
        import rerun as rr
        from aeroctl.rrd import RrdWriter
        rows = 20000
        t = np.arange(rows) * 1e-3
        cols = {"t_s": t, "tick": np.arange(rows), "h_m": 0.01 * np.sin(t), "alpha_rad": np.cos(t),
                "flap_applied_rad": t * 0, "U_mps": t * 0 + 19.0}
        with tempfile.TemporaryDirectory() as td:
            tb, ts = [], []
            for r in range(max(3, reps // 2)):
                t0 = time.perf_counter()
                w = RrdWriter(Path(td) / f"b{r}.rrd")
                w.write_columns(cols)
                w.close()
                tb.append(rows / (time.perf_counter() - t0))
                m = 2000
                rec = rr.RecordingStream("aeroctl-bench")
                rec.save(str(Path(td) / f"s{r}.rrd"))
                t0 = time.perf_counter()
                for k in range(m):
                    rec.set_time("time", duration=float(t[k]))
                    rec.log("plunge/h", rr.Scalars(float(cols["h_m"][k])))
                    rec.log("pitch/alpha", rr.Scalars(float(cols["alpha_rad"][k])))
                rec.flush()
                ts.append(m / (time.perf_counter() - t0))
                rec.disconnect()
        out["rrd_batched_rows_per_s_wall"] = med(tb)
        out["rrd_per_sample_rows_per_s_wall"] = med(ts)
        out["rrd_ratio_batched_over_per_sample"] = med(tb) / med(ts)
        out["rrd_ratio_per_sample_over_1khz"] = med(ts) / 1000.0
    except Exception as exc:  # report, do not hide: the bench still prints the rest
        out["rrd"] = f"failed: {type(exc).__name__}: {exc}"
    return out


# ---------------------------------------------------------------------------- 5. design
def bench_design(reps):
    from aeroctl.design import design_gainset
    from aeroctl.flutter import sweep
    from aeroctl.model import load_model, state_space
    rig = load_model(MODEL)
    tf, tdz, teig = [], [], []
    for _ in range(reps):
        t0 = time.process_time()
        res = sweep(rig)
        tf.append(time.process_time() - t0)
        # Peer: the bare numpy work of the same grid (build A(U), eigvals) with no analysis.
        t0 = time.process_time()
        for U in np.arange(0.5, 40.0 + 1e-9, 0.1):
            np.linalg.eigvals(state_space(rig, U)[0])
        teig.append(time.process_time() - t0)
    speeds = list(np.linspace(1.0, 37.0, 20))
    for _ in range(max(1, reps // 3)):
        t0 = time.process_time()
        design_gainset(rig, speeds, "bench-20", str(MODEL))
        tdz.append(time.process_time() - t0)
    return {"flutter_sweep_cpu_s": med(tf), "flutter_speed_mps": res.flutter_speed_mps,
            "flutter_sweep_over_bare_eig_grid": med(tf) / med(teig),
            "schedule_20_points_cpu_s": med(tdz),
            "schedule_per_point_over_flutter_sweep": med(tdz) / 20 / med(tf)}


# ------------------------------------------------------------------------------- report
def table(res):
    s = res["sim_speed"]
    rows = [
        ("1 runner real-time factor (CPU)", f"{s['runner_rtf_cpu']:.0f}x", "target >= 2000x"),
        ("1 runner real-time factor (wall)", f"{s['runner_rtf_wall']:.0f}x", ""),
        ("1 numpy RK4 loop real-time factor", f"{s['numpy_loop_rtf']:.2f}x", ""),
        ("1 python-control forced_response RTF", f"{s['control_forced_response_rtf']:.0f}x", "linear, 24 st."),
        ("1 runner / numpy loop", f"{s['ratio_runner_over_numpy']:.0f}x", "target >= 300x"),
        ("1 runner / python-control", f"{s['ratio_runner_over_control']:.1f}x", ""),
        ("1 runner ns per RK4 sub-step", f"{s['runner_cost_per_substep_ns']:.0f}", "slope 1..16"),
        ("1 runner ns per tick, fixed part", f"{s['runner_cost_fixed_per_tick_ns']:.0f}", "intercept"),
        ("1 runner process start (CPU)", f"{s['runner_startup_cpu_s'] * 1e3:.2f} ms",
         f"{s['runner_startup_share_of_10s_run']:.0%} of the 10 s run"),
        ("1 runner RTF without the start", f"{s['runner_rtf_cpu_without_startup']:.0f}x", ""),
        ("1 observer+fb 12/8, 16/8 states", f"{s['obs_cost_ratio_12_over_8']:.2f}, "
         f"{s['obs_cost_ratio_16_over_8']:.2f}", "n^2: 2.25, 4.0"),
        ("1 tick share: plant / obs / rest", "{:.0%} / {:.0%} / {:.0%}".format(
            *s["tick_breakdown_fraction"].values()), ""),
    ]
    sw = res.get("sweeps")
    if sw:
        f, m = sw["flutter_search"], sw["monte_carlo"]
        rows += [
            ("2 flutter search: speed (linear model)", f"{f['speed_mps']:.2f} ({f['linear_model_speed_mps']:.2f}) m/s",
             f"{f['runs']} runs"),
            ("2 flutter search runs/s (2 workers)", f"{f['runs_per_s_wall']:.1f}", "wall"),
            ("2 Monte Carlo runs/s (2 workers)", f"{m['runs_per_s_wall_2_workers']:.1f}", f"{m['runs']} runs"),
            ("2 Monte Carlo speed-up 2 vs 1 worker", f"{m['speedup_2_over_1']:.2f}x", "bound 2.0"),
        ]
    t = res["tick_cost"]
    rows.append(("3 ARM instructions per tick / floor",
                 ", ".join(f"{k} {v:.1f}x" for k, v in t.get("ratio_over_floor", {}).items()) or "pending",
                 f"floor {t['floor_instructions']}"))
    ln = res["link"]
    rows += [
        ("4 telemetry wire / payload bytes", f"{ln['telemetry_wire_bytes']} / {ln['telemetry_payload_bytes']}"
         f" = {ln['overhead_ratio_wire_over_payload']:.3f}", ""),
        ("4 max telemetry rate at 921600 baud", f"{ln['max_telemetry_hz_921600']:.0f} Hz", "8N1"),
        ("4 Python decode / link frame rate", f"{ln['ratio_decode_over_link_rate']:.1f}x", ""),
    ]
    if "rrd_ratio_batched_over_per_sample" in ln:
        rows += [("4 rerun batched / per-sample log", f"{ln['rrd_ratio_batched_over_per_sample']:.0f}x", ""),
                 ("4 rerun per-sample rate / 1 kHz", f"{ln['rrd_ratio_per_sample_over_1khz']:.1f}x", "")]
    bl = ln.get("bridge_logger", {})
    if "sustained_lossless_hz" in bl:
        rows.append(("4 bridge + logger lossless msgs/s", f"{bl['sustained_lossless_hz']:.0f} Hz",
                     f"{bl['ratio_over_full_tick_rate']:.1f}x the 1 kHz tick (pty flood)"))
    else:
        rows.append(("4 bridge + logger", str(bl.get("status", "pending")), ""))
    d = res["design"]
    rows += [("5 flutter sweep (CPU)", f"{d['flutter_sweep_cpu_s']:.2f} s",
              f"{d['flutter_sweep_over_bare_eig_grid']:.2f}x bare eig grid"),
             ("5 20-point schedule design (CPU)", f"{d['schedule_20_points_cpu_s']:.2f} s",
              f"{d['schedule_per_point_over_flutter_sweep']:.2f}x sweep per point")]
    w = max(len(r[0]) for r in rows)
    lines = [f"{'figure'.ljust(w)}  {'value':<24} note", "-" * (w + 40)]
    lines += [f"{a.ljust(w)}  {b:<24} {c}" for a, b, c in rows]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and runs")
    ap.add_argument("--out", default=str(BUILD / "bench" / "results.json"))
    ap.add_argument("--skip-sweeps", action="store_true")
    ap.add_argument("--skip-bridge", action="store_true", help="no bridge + logger flood")
    a = ap.parse_args()
    reps = 3 if a.quick else 7
    from aeroctl.simrun import write_runner_gains
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="aeroctl-bench-") as td:
        tmp = Path(td)
        gains_bin = write_runner_gains(paper_gainset(tmp), tmp / "gains.bin")
        rig_file(tmp)
        t0 = time.perf_counter()
        res = {"machine": {"host": platform.node(), "cpu": _cpu_name(), "cores": os.cpu_count(),
                           "python": platform.python_version(), "load_avg_at_start": os.getloadavg()},
               "command": "make bench" + (" (quick)" if a.quick else ""),
               "repetitions": reps}
        res["sim_speed"] = bench_sim_speed(tmp, gains_bin, reps, a.quick)
        if not a.skip_sweeps:
            res["sweeps"] = bench_sweeps(tmp, gains_bin, a.quick)
        res["tick_cost"] = bench_tick_cost()
        res["link"] = bench_link(reps)
        if not a.skip_bridge:
            from bridge_flood import sustained_rate
            res["link"]["bridge_logger"] = sustained_rate(
                tmp, rates=(500, 1000) if a.quick else (500, 1000, 2000, 4000),
                seconds=2.0 if a.quick else 4.0)
        res["design"] = bench_design(max(3, reps // 2))
        res["machine"]["load_avg_at_end"] = os.getloadavg()
        res["bench_wall_s"] = time.perf_counter() - t0
    out.write_text(json.dumps(res, indent=2, default=float) + "\n")
    print(table(res))
    print(f"\nresults: {out}  ({res['bench_wall_s']:.0f} s, load {res['machine']['load_avg_at_start'][0]:.1f})")
    return 0


def _cpu_name():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    sys.exit(main())
