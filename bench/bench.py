"""Benchmarks: prints one table and writes build/bench/results.json.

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
TICK_ELFS = (BUILD / "stm32f4" / "tickcost.elf", BUILD / "stm32f4" / "tickcost-fixed.elf")
PLUGIN = BUILD / "qemu-plugin" / "insn_window.so"
PAPER = dict(speed=19.06, ic="0.01,0", cam="nonlinear", duration=10.0)
# The runner's target scenario: 60 s closed loop at 20 m/s, nonlinear cam, float build.
TARGET = dict(speed=20.0, ic="0.01,0", cam="nonlinear", duration=60.0)
TARGETS = {
    "runner_rtf": 3000,
    "ratio_runner_over_numpy": 500,
    "arm_float_armed": 1500,
    "arm_fixed_armed": 2000,
    "arm_float_worst_with_link": 3000,
    "telemetry_hz": 1000,
    "log_ingest_hz": 50000,
}
H_COUNT_M = 1e-5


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
            from aeroctl.simrun import write_runner_model

            _RIG["txt"] = str(write_rig_files(str(MODEL), Path(tmp) / "rig")[1])
            # the model as aeroctl.simrun hands it to the runner (its runner form)
            _RIG["model"] = str(write_runner_model(MODEL, Path(tmp) / "rig" / "model.bin"))
    return _RIG["txt"]


def runner_argv(
    out,
    gains_bin,
    duration,
    speed=PAPER["speed"],
    substeps=None,
    model=None,
    ic=PAPER["ic"],
    cam=PAPER["cam"],
    extra=(),
):
    # The rig text carries only firmware-side constants (servo calibration, encoder scales),
    # which the Monte-Carlo model edits leave alone, so one file serves every run.
    rig = _RIG.get("txt")
    model = model or _RIG.get("model") or MODEL
    a = [str(RUNNER), "--model", str(model)] + (["--rig", rig] if rig else [])
    a += ["--duration", repr(duration), "--speed", repr(speed), "--ic", ic, "--cam", cam]
    a += ["--batch", str(out)] if str(out).endswith(".batch") else ["--out", str(out)]
    if substeps is not None:
        a += ["--substeps", str(substeps)]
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
        np.array([[rig.m_T, rig.S_alpha], [rig.S_alpha, rig.I_alpha]]), np.array([0.0, 1.0])
    )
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


# the runner's default pre-roll (sim_opts.c): ticks before the release that every run pays
PREROLL_S = 1.5


def _target_argv(out, gains_bin, substeps=None, ic=TARGET["ic"], duration=TARGET["duration"], stages=False):
    """The target scenario; stages: every sub-step through the four RK4 stages (--rk4-stages,
    the runner before the transition matrices, bit for bit); with substeps=4 the runner before
    the single-step default."""
    return runner_argv(
        out,
        gains_bin,
        duration,
        speed=TARGET["speed"],
        ic=ic,
        cam=TARGET["cam"],
        substeps=substeps,
        extra=["--rk4-stages"] if stages else [],
    )


def _callgrind_instructions(argv):
    """x86 instructions of one runner process under callgrind (load-independent), or None."""
    import shutil

    if not shutil.which("valgrind"):
        return None
    with tempfile.TemporaryDirectory() as td:
        r = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={td}/cg"] + argv, capture_output=True, text=True
        )
        m = re.search(r"Collected\s*:\s*(\d+)", r.stderr)
        return int(m.group(1)) if m else None


def _instructions_per_tick(make_argv):
    """x86 instructions per tick: of a whole 60 s run (start-up and pre-roll included), and per
    steady tick (the 60 s run less a 10 s one, over the 50,000 ticks between them)."""
    i60, i10 = _callgrind_instructions(make_argv(60.0)), _callgrind_instructions(make_argv(10.0))
    if i60 is None or i10 is None:
        return {"whole_run": None, "steady": None}
    return {"whole_run": i60 / ((60.0 + PREROLL_S) * 1000), "steady": (i60 - i10) / 50000}


def _agreement(tmp, gains_bin):
    """The runner (transition matrices) against the runner before them (--rk4-stages, the four
    stages of the same RK4 step) and the older 4-sub-step runner (--rk4-stages --substeps 4), and the chaos
    floor: the four-stage runner against itself with the release moved by 1e-13 m. Max |dh| in
    encoder counts, over the transient (first 3 s, the wing above a few counts) and the 60 s."""
    from aeroctl.runfile import read_run

    runs = {}
    for name, sub, stages, ic in (
        ("new", None, False, TARGET["ic"]),
        ("stages", None, True, TARGET["ic"]),
        ("old", 4, True, TARGET["ic"]),
        ("stages_perturbed", None, True, "0.0100000000001,0"),
    ):
        run_child(_target_argv(tmp / f"agree_{name}", gains_bin, substeps=sub, ic=ic, stages=stages))
        r = read_run(tmp / f"agree_{name}" / "run.bin")
        runs[name] = (np.asarray(r["t_s"]), np.asarray(r["h_m"]), np.asarray(r["alpha_rad"]))
    t = runs["stages"][0]
    early = t < 3.0
    a_count = 2 * math.pi / 10000

    def diff(a, b):
        dh = np.abs(runs[a][1] - runs[b][1])
        da = np.abs(runs[a][2] - runs[b][2])
        return {
            "transient_max_dh_counts": float(dh[early].max() / H_COUNT_M),
            "transient_max_dalpha_counts": float(da[early].max() / a_count),
            "run_max_dh_counts": float(dh.max() / H_COUNT_M),
            "run_max_dalpha_counts": float(da.max() / a_count),
        }

    hunting = t > 10.0
    return {
        "new_vs_stages": diff("new", "stages"),
        "new_vs_old": diff("new", "old"),
        "chaos_floor_stages_vs_perturbed_1e-13m": diff("stages", "stages_perturbed"),
        "rms_h_counts_after_10s": {k: float(np.sqrt(np.mean(v[1][hunting] ** 2)) / H_COUNT_M) for k, v in runs.items()},
        "note": "after ~5 s the closed loop hunts inside one count and its trajectory is chaotic: "
        "a 1e-13 m change of the release moves it as much as the change of rounding",
    }


def bench_sim_speed(tmp, gains_bin, reps, quick):
    from aeroctl.model import load_model

    rig = load_model(MODEL)
    ctl = closed_loop_arrays()
    d = TARGET["duration"]
    one = tmp / "one.batch"
    one.write_text("--name target\n")
    ten = tmp / "ten.batch"
    ten.write_text("--name target\n" * 10)
    # the runner as it is: run file, batch (one scenario), batch of 10 (start paid once);
    # and as it was (4 RK4 sub-steps per tick, the same binary), in the same run
    rf = [run_child(_target_argv(tmp / "target", gains_bin)) for _ in range(reps)]
    b1 = [run_child(_target_argv(one, gains_bin))[1] for _ in range(reps)]
    b10 = [run_child(_target_argv(ten, gains_bin))[1] / 10 for _ in range(max(3, reps // 2))]
    # before: the four RK4 stages per tick (the runner before the transition matrices), batch;
    # and 4 sub-steps of them with a run file (the older runner); interleaved with
    # the batch runs above so that all see the same load
    stg, old = [], []
    for _ in range(reps):
        stg.append(run_child(_target_argv(one, gains_bin, stages=True))[1])
        b1.append(run_child(_target_argv(one, gains_bin))[1])
    for _ in range(max(3, reps // 2)):
        old.append(run_child(_target_argv(tmp / "target_old", gains_bin, substeps=4, stages=True))[1])
    runner_wall, runner_cpu = med([w for w, _ in rf]), med([c for _, c in rf])
    batch_cpu, batch10_cpu, old_cpu, stages_cpu = med(b1), med(b10), med(old), med(stg)
    np_s = 0.2 if quick else 1.0
    tn = []
    for _ in range(max(3, reps // 2)):
        t0 = time.process_time()
        numpy_loop(np_s, ctl, rig)
        tn.append((time.process_time() - t0) / np_s)
    numpy_cpu_per_s = med(tn)
    startup = med(
        [run_child(runner_argv(tmp / "start", gains_bin, 0.001, extra=["--preroll", "0.2"]))[1] for _ in range(reps)]
    )
    # the same start as x86 instructions (callgrind: the gain-set and model parse, the upload's
    # hashing, 200 pre-roll ticks; the kernel's exec and page faults are not counted)
    startup_insns = _callgrind_instructions(runner_argv(tmp / "start", gains_bin, 0.001, extra=["--preroll", "0.2"]))
    micro = json.loads(
        subprocess.run([str(COST_HOST), str(MODEL), str(reps)], check=True, capture_output=True, text=True).stdout
    )
    ipt_new = _instructions_per_tick(lambda dur: _target_argv(one, gains_bin, duration=dur))
    ipt_stages = _instructions_per_tick(lambda dur: _target_argv(one, gains_bin, duration=dur, stages=True))
    i_old = _callgrind_instructions(_target_argv(tmp / "cg_old", gains_bin, substeps=4, duration=10.0, stages=True))
    ipt_old = i_old / ((10.0 + PREROLL_S) * 1000) if i_old else None
    return {
        "scenario": "20 m/s, 0.01 m plunge release, nonlinear cam, Coulomb friction "
        "(model magnitudes), servo limits and 50 Hz frames, quantised encoders, 1 kHz "
        "tick, 60 s, closed loop with " + str(GAINS.relative_to(REPO)) + ", float build",
        "runner_cpu_s": runner_cpu,
        "runner_wall_s": runner_wall,
        "runner_rtf_cpu": d / runner_cpu,
        "runner_rtf_wall": d / runner_wall,
        "batch_rtf_cpu": d / batch_cpu,
        "batch10_rtf_cpu_per_scenario": d / batch10_cpu,
        "before_rtf_cpu_4_substeps_run_file": d / old_cpu,
        "speedup_batch_over_before": old_cpu / batch_cpu,
        "rk4_stages_batch_rtf_cpu": d / stages_cpu,
        "speedup_batch_over_rk4_stages": stages_cpu / batch_cpu,
        "numpy_loop_rtf": 1.0 / numpy_cpu_per_s,
        "ratio_runner_over_numpy": numpy_cpu_per_s * d / batch_cpu,
        "ratio_run_file_runner_over_numpy": numpy_cpu_per_s * d / runner_cpu,
        "targets": {"runner_rtf": TARGETS["runner_rtf"], "ratio_runner_over_numpy": TARGETS["ratio_runner_over_numpy"]},
        "runner_startup_cpu_s": startup,
        "runner_startup_x86_instructions_callgrind": startup_insns,
        "x86_instructions_per_tick_callgrind": {
            "now_batch": ipt_new,
            "rk4_stages_batch": ipt_stages,
            "before_4_substeps_run_file_whole_10s_run": ipt_old,
        },
        "plant_step_ns_vs_substeps": micro["plant_step_ns"],
        "obs_feedback_ns_vs_states": micro["obs_feedback_ns"],
        "agreement": _agreement(tmp, gains_bin),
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
    run_child(
        runner_argv(out, None, 6.0, speed=u, cam="linear", ic="0.001,0", extra=["--friction", "none", "--no-stops"])
    )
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


def monte_carlo(tmp, n_runs, workers, seed=9):
    """`aeroctl montecarlo`'s engine: n_runs at 19.06 m/s from 10 mm, +-10 % on I_alpha,
    k_alpha, c_h, c_alpha, encoder noise 0..1 count, 5 s each, on `workers` runner processes.
    Returns (wall s, CPU s of the runner processes, verdicts)."""
    from aeroctl.campaign import Spread, montecarlo_scenarios, run_campaign
    from aeroctl.simrun import Scenario

    base = Scenario(model=str(MODEL), gains=str(GAINS), cam="nonlinear", duration_s=5.0, speed_mps=0.0)
    spreads = [
        Spread(k, 0.1)
        for k in (
            "pitch_inertia_kg_m2",
            "pitch_stiffness_nm_per_rad",
            "plunge_damping_kg_per_s",
            "pitch_damping_kg_m2_per_s",
        )
    ]
    draws = montecarlo_scenarios(
        base, n_runs, (19.06, 19.06), (0.01, 0.01), spreads, (0.0, 1.0), seed, tmp / f"mc{workers}"
    )
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = run_campaign([sc for sc, _ in draws], workers=workers, progress=False)
    wall = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    return wall, cpu, [r["verdict"] for r in res]


def bench_sweeps(tmp, gains_bin, quick):
    from aeroctl.flutter import sweep
    from aeroctl.model import load_model

    out = {}
    t0 = time.perf_counter()
    u_f, runs = flutter_search(tmp, 2)
    w2 = time.perf_counter() - t0
    lin = sweep(load_model(MODEL)).flutter_speed_mps
    out["flutter_search"] = {
        "speed_mps": u_f,
        "linear_model_speed_mps": lin,
        "runs": runs,
        "wall_s": w2,
        "runs_per_s_wall": runs / w2,
        "run": "6 s open loop, linear cam, no friction/stops",
    }
    n = 40 if quick else 200
    w1, c1, _ = monte_carlo(tmp, n, 1)
    w2, c2, verdicts = monte_carlo(tmp, n, 2)
    rps1, rps2 = n / w1, n / w2
    counts = {v: verdicts.count(v) for v in sorted(set(verdicts))}
    out["monte_carlo"] = {
        "runs": n,
        "wall_s": w2,
        "runs_per_s_wall_2_workers": rps2,
        "runs_per_s_wall_1_worker": rps1,
        "speedup_2_over_1": rps2 / rps1,
        "runner_cpu_s_per_run": c2 / n,
        "simulated_s_per_cpu_s": 5.0 * n / c2,
        "verdicts": counts,
        "engine": "aeroctl.campaign.run_campaign (aeroctl montecarlo)",
        "run": "5 s closed loop at 19.06 m/s, ±10 % on I_alpha, k_alpha, "
        "c_h, c_alpha, encoder noise 0..1 count; the same runs on 1 and 2 workers",
    }
    return out


# ------------------------------------------------------------------------- 3. tick cost
def bench_tick_cost():
    """ARM instructions per armed control tick, measured now: the tick-cost images in QEMU with
    the counting plugin (tools/qemu-plugin/tick_cost.py, what `make tick-cost` runs)."""
    n, m = 12, 2
    # C x^ is one product per row: the rig's C picks single states (gains_entry_t.c_col1)
    macs = {"Phi_xhat": n * n, "Gamma_u": n, "C_xhat": m, "L_e": n * m, "K_xhat": n}
    total = sum(macs.values())
    floor = 2 * total  # one MAC and one coefficient load each (x^ and e stay in registers)
    d = {
        "mac_count": macs,
        "mac_total": total,
        "floor_instructions": floor,
        "floor_rule": "1 instruction per multiply-accumulate + 1 load per matrix coefficient",
        "targets": {
            "float_armed": TARGETS["arm_float_armed"],
            "fixed_armed": TARGETS["arm_fixed_armed"],
            "float_worst_with_telemetry_and_link": TARGETS["arm_float_worst_with_link"],
        },
    }
    sys.path.insert(0, str(REPO / "tools" / "qemu-plugin"))
    try:
        import tick_cost as tc

        for build, elf in (("float", TICK_ELFS[0]), ("fixed", TICK_ELFS[1])):
            if not elf.exists() or not PLUGIN.exists():
                raise tc.TickCostError(f"{elf.relative_to(REPO)} or the plugin not built (make tick-cost)")
            sm = tc.summarize(tc.measure(elf, PLUGIN))
            d.setdefault("instructions_per_tick", {})[build] = sm
            d.setdefault("ratio_over_floor", {})[build] = sm["armed_median"] / floor
            if build == "float":  # the whole tick as main.c runs it: link in and out, telemetry, ISRs
                run = tc.measure(elf, PLUGIN, symbol=tc.TICK_SYMBOL)
                w = tc.summarize(run)
                u0, u1 = run["upload"]
                w["gain_upload_max"] = max(run["counts"][u0:u1])
                d["worst_with_telemetry_and_link"] = w
        d["status"] = "measured in this run (QEMU netduinoplus2, insn_window plugin)"
    except Exception as exc:  # report, do not hide: the bench still prints the rest
        d["status"] = f"not measured: {type(exc).__name__}: {exc}"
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
    out = {
        "telemetry_payload_bytes": payload,
        "telemetry_wire_bytes": wire,
        "overhead_ratio_wire_over_payload": wire / payload,
        "max_telemetry_hz_921600": max_rate,
        "baud_needed_for_1khz_8n1": wire * 10 * 1000,
        "max_telemetry_hz_by_baud": {str(b): b / 10 / wire for b in (921600, 2000000, 3000000)},
        "encode_frames_per_s": med(enc),
        "decode_frames_per_s": med(dec),
        "decoded_ok": len(got) == n,
        "ratio_decode_over_link_rate": med(dec) / max_rate,
    }
    # rerun: batched columns vs one log call per sample.
    try:
        import rerun as rr
        from aeroctl.rrd import RrdWriter

        rows = 20000
        t = np.arange(rows) * 1e-3
        cols = {
            "t_s": t,
            "tick": np.arange(rows),
            "h_m": 0.01 * np.sin(t),
            "alpha_rad": np.cos(t),
            "flap_applied_rad": t * 0,
            "U_mps": t * 0 + 19.0,
        }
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
    from aeroctl.design import apply_weight_overrides, default_weights, design_gainset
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
    # the committed schedule's weights (gains/sets/schedule-servo-1-37.toml: h normalised by
    # 0.02 m, the flap rate by the servo's 4.75 rad/s); with the default weights the loop with
    # observer is not stable at 23.7 m/s and design_gainset refuses the schedule
    w = apply_weight_overrides(default_weights(rig), {"h": 0.02, "beta_dot": 4.75})
    for _ in range(max(1, reps // 3)):
        t0 = time.process_time()
        design_gainset(rig, speeds, "bench-20", str(MODEL), weights=w)
        tdz.append(time.process_time() - t0)
    return {
        "flutter_sweep_cpu_s": med(tf),
        "flutter_speed_mps": res.flutter_speed_mps,
        "flutter_sweep_over_bare_eig_grid": med(tf) / med(teig),
        "schedule_20_points_cpu_s": med(tdz),
        "schedule_per_point_over_flutter_sweep": med(tdz) / 20 / med(tf),
    }


def bench_cli_start(reps):
    """Start-up of a verb as a person meets it (every verb under 0.3 s): wall and CPU
    of `aeroctl status --help` and `aeroctl arm --help` against the bare interpreter start
    (`python -c pass`, the floor no verb can beat) and `aeroctl --help` (every verb loaded)."""
    exe = str(REPO / ".venv" / "bin" / "aeroctl")
    py = str(REPO / ".venv" / "bin" / "python")
    cases = {
        "status_help": [exe, "status", "--help"],
        "arm_help": [exe, "arm", "--help"],
        "all_verbs_help": [exe, "--help"],
        "python_bare": [py, "-c", "pass"],
    }
    out = {}
    for name, argv in cases.items():
        walls, cpus = zip(*(run_child(argv) for _ in range(reps)))
        out[f"{name}_wall_s"], out[f"{name}_cpu_s"] = med(walls), med(cpus)
    out["status_help_over_bare_python_wall"] = out["status_help_wall_s"] / out["python_bare_wall_s"]
    out["bound_s"] = 0.3
    return out


# ------------------------------------------------------------------------------- report
def _met(value, target, higher_is_better=True):
    if value is None:
        return "not measured"
    ok = value >= target if higher_is_better else value <= target
    return "met" if ok else f"MISSED ({value / target:.2f}x the target)"


def table(res):
    s = res["sim_speed"]
    ag = s["agreement"]
    ipt = s["x86_instructions_per_tick_callgrind"]
    rows = [
        ("1 runner RTF, batch (CPU)", f"{s['batch_rtf_cpu']:.0f}x", ">= 3000x", _met(s["batch_rtf_cpu"], 3000)),
        ("1 runner RTF, batch of 10, per run", f"{s['batch10_rtf_cpu_per_scenario']:.0f}x", "", ""),
        (
            "1 runner RTF, run file (CPU, wall)",
            f"{s['runner_rtf_cpu']:.0f}x ({s['runner_rtf_wall']:.0f}x)",
            "",
            "18 MB run file",
        ),
        (
            "1 runner RTF, four RK4 stages (batch)",
            f"{s['rk4_stages_batch_rtf_cpu']:.0f}x",
            "",
            f"before the transition; batch is {s['speedup_batch_over_rk4_stages']:.2f}x it",
        ),
        (
            "1 runner RTF before (4 sub-steps, file)",
            f"{s['before_rtf_cpu_4_substeps_run_file']:.0f}x",
            "",
            f"batch is {s['speedup_batch_over_before']:.1f}x it",
        ),
        (
            "1 x86 instructions per steady tick",
            f"{ipt['now_batch']['steady']:.0f}" if ipt["now_batch"]["steady"] else "-",
            f"stages {ipt['rk4_stages_batch']['steady']:.0f}" if ipt["rk4_stages_batch"]["steady"] else "",
            "callgrind, load-independent",
        ),
        (
            "1 x86 instructions per tick, whole run",
            f"{ipt['now_batch']['whole_run']:.0f}" if ipt["now_batch"]["whole_run"] else "-",
            f"stages {ipt['rk4_stages_batch']['whole_run']:.0f}" if ipt["rk4_stages_batch"]["whole_run"] else "",
            "start-up and pre-roll included",
        ),
        (
            "1 runner / numpy loop",
            f"{s['ratio_runner_over_numpy']:.0f}x",
            ">= 500x",
            _met(s["ratio_runner_over_numpy"], 500),
        ),
        (
            "1 vs four stages, transient max |dh|",
            f"{ag['new_vs_stages']['transient_max_dh_counts']:.2g} counts",
            "<< 1 count",
            _met(ag["new_vs_stages"]["transient_max_dh_counts"], 0.01, False),
        ),
        (
            "1 vs four stages, 60 s max |dh|",
            f"{ag['new_vs_stages']['run_max_dh_counts']:.2g} counts",
            "",
            f"chaos floor {ag['chaos_floor_stages_vs_perturbed_1e-13m']['run_max_dh_counts']:.2g} (1e-13 m)",
        ),
        (
            "1 vs the older 4-sub-step runner, transient |dh|",
            f"{ag['new_vs_old']['transient_max_dh_counts']:.2g} counts",
            "",
            "4 sub-steps",
        ),
        ("1 runner process start (CPU)", f"{s['runner_startup_cpu_s'] * 1e3:.2f} ms", "", "0.2 s pre-roll"),
        (
            "1 runner process start, x86 instructions",
            f"{s['runner_startup_x86_instructions_callgrind'] / 1e6:.2f} M"
            if s.get("runner_startup_x86_instructions_callgrind")
            else "-",
            "",
            "callgrind, user space only",
        ),
    ]
    sw = res.get("sweeps")
    if sw:
        f, m = sw["flutter_search"], sw["monte_carlo"]
        rows += [
            (
                "2 flutter search: speed (linear model)",
                f"{f['speed_mps']:.2f} ({f['linear_model_speed_mps']:.2f}) m/s",
                "",
                f"{f['runs']} runs",
            ),
            (
                "2 Monte Carlo runs/s (2 workers, wall)",
                f"{m['runs_per_s_wall_2_workers']:.1f}",
                "",
                f"{m['runs']} runs: " + ", ".join(f"{k} {v}" for k, v in m["verdicts"].items()),
            ),
            ("2 Monte Carlo speed-up 2 vs 1 worker", f"{m['speedup_2_over_1']:.2f}x", "bound 2.0", "same runs"),
            ("2 Monte Carlo simulated s per CPU s", f"{m['simulated_s_per_cpu_s']:.0f}", "", "incl. process starts"),
        ]
    t = res["tick_cost"]
    ipt_arm = t.get("instructions_per_tick", {})
    for build, target in (("float", 1500), ("fixed", 2000)):
        v = ipt_arm.get(build, {}).get("armed_median")
        rows.append(
            (
                f"3 ARM armed tick, {build} (median)",
                f"{v}" if v else "-",
                f"<= {target}",
                _met(v, target, False) if v else t["status"][:40],
            )
        )
    w = t.get("worst_with_telemetry_and_link", {}).get("armed_max")
    rows.append(
        (
            "3 ARM worst tick + telemetry + link",
            f"{w}" if w else "-",
            "<= 3000",
            _met(w, 3000, False) if w else t["status"][:40],
        )
    )
    ln = res["link"]
    rows += [
        (
            "4 telemetry frame wire / payload B",
            f"{ln['telemetry_wire_bytes']} / {ln['telemetry_payload_bytes']}",
            "",
            "",
        ),
        (
            "4 telemetry rate at the old 921600 Bd",
            f"{ln['max_telemetry_hz_921600']:.0f} Hz",
            "",
            "bound: the line (8N1) over the frame's wire bytes; the board runs 2 Mbaud (next row)",
        ),
        (
            "4 telemetry rate at 2 Mbaud",
            f"{ln['max_telemetry_hz_by_baud']['2000000']:.0f} Hz",
            ">= 1000 Hz",
            _met(ln["max_telemetry_hz_by_baud"]["2000000"], 1000),
        ),
        ("4 Python decode / link frame rate", f"{ln['ratio_decode_over_link_rate']:.1f}x", "", ""),
    ]
    bl = ln.get("bridge_logger", {})
    if "sustained_lossless_hz" in bl:
        rows.append(
            (
                "4 bridge + logger lossless msgs/s",
                f"{bl['sustained_lossless_hz']:.0f} Hz",
                ">= 1000",
                _met(bl["sustained_lossless_hz"], 1000),
            )
        )
    li = ln.get("log_ingest", {})
    if "sustained_lossless_hz" in li:
        lf = li.get("long_flood", {})
        lossless_long = li.get("long_flood_lossless", False)
        rows.append(
            (
                "5 aeroctl log lossless msgs/s (offered)",
                f"{li['sustained_lossless_hz']:.0f}",
                f">= {li['target_hz']:.0f}",
                (
                    _met(li["sustained_lossless_hz"], li["target_hz"])
                    if lossless_long or li["sustained_lossless_hz"] < li["target_hz"]
                    else "MISSED (not sustained: the long flood below lost messages)"
                )
                + f" ({li['seconds_per_run']:.0f} s floods)",
            )
        )
        rows.append(
            (
                f"5 aeroctl log at {li['target_hz'] / 1000:.0f}k msg/s for {lf.get('sent', 0) / li['target_hz']:.0f} s: got / sent",
                f"{lf.get('received', 0)} / {lf.get('sent', 0)}",
                "lossless",
                ("met" if lossless_long else "MISSED")
                + f" (publisher kept {lf.get('achieved_hz', 0):.0f}/s; "
                + (
                    f"C receiver, 2 buffers of {li['logger_config']['rx_buffer_bytes'] >> 20} MiB)"
                    if li.get("receiver") == "c"
                    else f"lcm-python receiver, queue {li['logger_config']['queue_capacity']})"
                ),
            )
        )
        last = li["runs"][-1] if li["runs"] else {}
        rows.append(
            (
                "5 last flood of the ladder: got / sent",
                f"{last.get('received', 0)} / {last.get('sent', 0)}",
                "",
                f"offered {last.get('offered_hz', 0):.0f}/s, publisher kept {last.get('achieved_hz', 0):.0f}/s",
            )
        )
        m = li.get("memory", {})
        if m.get("flat") is None:
            rows.append(("5 logger RssAnon growth in the long flood", "-", "flat", "not measured"))
        else:
            rows.append(
                (
                    "5 logger RssAnon growth in the long flood",
                    f"{m['growth_kib'] / 1024:.1f} MiB ({m.get('second_half_minus_first_kib', 0) / 1024:+.1f})",
                    f"<= {m['bound_kib'] / 1024:.1f} MiB",
                    ("met" if m["flat"] else "MISSED")
                    + f" (bound: {'the C receiver' if li.get('receiver') == 'c' else 'a full LCM queue'}"
                    + f" + 2 batches of {li['logger_config']['flush_rows']} rows, any flood length;"
                    + " (+x): 2nd half over 1st, with the receiver's backlog)",
                )
            )
        lo = li.get("loaded_flood", {})
        if lo:
            rows.append(
                (
                    f"5 aeroctl log at {li['target_hz'] / 1000:.0f}k msg/s for {lo.get('sent', 0) / li['target_hz']:.0f} s"
                    f" beside {lo.get('competitors', 0)} CPU-bound processes: got / sent",
                    f"{lo.get('received', 0)} / {lo.get('sent', 0)}",
                    "lossless",
                    ("met" if li.get("loaded_flood_lossless") else "MISSED")
                    + f" (runnable tasks {lo.get('runnable_tasks_mean', float('nan')):.1f} on {os.cpu_count()} cores,"
                    + f" load {lo.get('load_avg_1min_at_end', float('nan')):.1f};"
                    + f" publisher kept {lo.get('achieved_hz', 0):.0f}/s)",
                )
            )
        us = li.get("logger_cpu_us_per_msg_median")
        ref = li.get("lcm_python_cpu_us_per_msg")
        target_us = li.get("cpu_target_us_per_msg", 5.0)
        rows.append(
            (
                f"5 aeroctl log CPU per message, all threads ({li.get('receiver', 'c')} receiver)",
                f"{us:.1f} us" if us else "-",
                f"<= {target_us:.0f} us",
                (
                    _met(us, target_us, higher_is_better=False)
                    + f" (median of the {li.get('logger_cpu_us_per_msg_floods_at_target', 0)} lossless floods at"
                    + f" {li['target_hz'] / 1000:.0f}k msg/s, {li['logger_msgs_per_cpu_s_median']:.0f} msgs per CPU s;"
                    + " CPU time: moves with the VM)"
                )
                if us
                else "not measured",
            )
        )
        rows.append(
            (
                "5 the same through lcm-python's receiver (--receiver lcm), same run",
                f"{ref:.1f} us" if ref else "-",
                "",
                f"{li['lcm_python_over_logger_cpu']:.1f}x the C receiver's"
                + (" (that flood lost messages)" if not li.get("lcm_python_flood", {}).get("lossless") else "")
                if ref and li.get("lcm_python_over_logger_cpu")
                else "not measured",
            )
        )
    d = res["design"]
    rows += [
        (
            "6 flutter sweep (CPU)",
            f"{d['flutter_sweep_cpu_s']:.2f} s",
            "",
            f"{d['flutter_sweep_over_bare_eig_grid']:.2f}x bare eig grid",
        ),
        (
            "6 20-point schedule design (CPU)",
            f"{d['schedule_20_points_cpu_s']:.2f} s",
            "",
            f"{d['schedule_per_point_over_flutter_sweep']:.2f}x sweep per point",
        ),
    ]
    c = res.get("cli_start")
    if c:
        rows += [
            (
                "6 `aeroctl status --help` start (wall, CPU)",
                f"{c['status_help_wall_s']:.3f} s, {c['status_help_cpu_s']:.3f} s",
                f"<= {c['bound_s']} s",
                f"{c['status_help_over_bare_python_wall']:.1f}x bare python",
            ),
            (
                "6 `aeroctl arm --help` / `aeroctl --help` (wall)",
                f"{c['arm_help_wall_s']:.3f} / {c['all_verbs_help_wall_s']:.3f} s",
                "",
                "all verbs loaded: the second",
            ),
        ]
    w = max(len(r[0]) for r in rows)
    lines = [f"{'figure'.ljust(w)}  {'value':<22} {'target':<11} status / note", "-" * (w + 60)]
    lines += [f"{a.ljust(w)}  {b:<22} {c:<11} {e}" for a, b, c, e in rows]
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
        res = {
            "machine": {
                "host": platform.node(),
                "cpu": _cpu_name(),
                "cores": os.cpu_count(),
                "python": platform.python_version(),
                "load_avg_at_start": os.getloadavg(),
            },
            "command": "make bench" + (" (quick)" if a.quick else ""),
            "repetitions": reps,
        }
        res["sim_speed"] = bench_sim_speed(tmp, gains_bin, reps, a.quick)
        if not a.skip_sweeps:
            res["sweeps"] = bench_sweeps(tmp, gains_bin, a.quick)
        res["tick_cost"] = bench_tick_cost()
        res["link"] = bench_link(reps)
        if not a.skip_bridge:
            from bridge_flood import sustained_rate

            res["link"]["bridge_logger"] = sustained_rate(
                tmp, rates=(500, 1000) if a.quick else (1000, 2000, 4000, 8000), seconds=2.0 if a.quick else 4.0
            )
        if not a.skip_bridge:
            from log_flood import ingest_rate

            res["link"]["log_ingest"] = ingest_rate(
                tmp,
                rates=(10_000, 50_000) if a.quick else (10_000, 25_000, 50_000, 75_000, 100_000),
                seconds=2.0 if a.quick else 3.0,
                target_hz=TARGETS["log_ingest_hz"],
                long_factor=2.0 if a.quick else 4.0,
            )
        res["design"] = bench_design(max(3, reps // 2))
        res["cli_start"] = bench_cli_start(reps)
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
