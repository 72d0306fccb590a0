"""The soak through the link (``tools/soak.py --via link``, ``make soak``): aeroctl-fw on a pty,
paced to the wall clock, ``aeroctl bridge`` on it, ``aeroctl log`` recording the bus, and the
operator's verbs (upload, airspeed, arm) as subprocesses, all in the LCM network of
``tests/groundstation/ops/ops_harness.py`` (a private namespace when root). Judged from the recording (LCM
log and rrd) against the firmware's --truth file; see tools/soak.py for the checks.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests" / "groundstation" / "ops"))

from ops_harness import PY, Net, Operator, Proc, make_key, plug, start_bridge_waiting  # noqa: E402

from aeroctl.errors import UserError  # noqa: E402
from aeroctl.gainset import load_gainset  # noqa: E402
from aeroctl.link import wire_const  # noqa: E402
from aeroctl.ops.logger import tick_gaps  # noqa: E402
from aeroctl.ops.runlog import load_recorded_run  # noqa: E402
from aeroctl.paths import DEFAULT_MODEL  # noqa: E402
from aeroctl.rigcodegen import write_rig_files  # noqa: E402
from aeroctl.rrd import read_rrd_scalars  # noqa: E402
from soak import estimator_check, gust_plan, output_error, rss_growth, rss_kib  # noqa: E402

FW_BINS = {"float": REPO / "build" / "host" / "aeroctl-fw", "fixed": REPO / "build" / "host" / "aeroctl-fw-fixed"}
N_XHAT = 16
LINK_BIT_TX_DROPPED = 1 << wire_const("status_t", "ERRBIT_TX_DROPPED")  # protocol/status_t.lcm


def _status(op: Operator) -> dict:
    r = op.run("status", "--json", timeout_s=120)
    if r.returncode != 0:
        raise UserError(f"status failed: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
    return json.loads(r.stdout)


def _verb(op: Operator, *args):
    r = op.run(*args, timeout_s=300)
    if r.returncode != 0:
        last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}"
        raise UserError(f"aeroctl {args[0]} failed: {last}")
    return r


def _fw_time(st: dict) -> float:
    return st["tick"] / st["tick_rate_hz"]


def read_truth(path: Path) -> np.ndarray:
    try:
        t = np.genfromtxt(path, delimiter=",", names=True, dtype=None, invalid_raise=False)
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot read the truth file: {exc}") from None
    return np.atleast_1d(t)


def estimator_errors(rec, truth, gs, entry: int, from_fw_s: float, tick_hz: float):
    """(firmware time, |C x^ - h|, |C x^ - alpha|) of every logged frame from ``from_fw_s`` on
    that has its truth line; x^ from the log, C of gain entry ``entry``."""
    ticks = np.asarray(rec["tick"], dtype=np.int64)
    late = ticks / tick_hz >= from_fw_s
    idx = np.searchsorted(truth["tick"], ticks[late])
    ok = (idx < len(truth)) & (truth["tick"][np.minimum(idx, len(truth) - 1)] == ticks[late])
    tr = truth[idx[ok]]
    xhat = np.stack([np.asarray(rec[f"xhat_{i}"])[late][ok] for i in range(N_XHAT)], axis=1)
    err_h, err_a = output_error(gs, np.full(len(tr), entry), xhat, tr["h_m"], tr["alpha_rad"])
    return ticks[late][ok] / tick_hz, err_h, err_a


def replot(out: Path, gains) -> Path:
    """Draw out/soak.png again from a finished link soak's files (soak.json, LCM log, truth)."""
    for f in ("soak.json", "truth.csv", "log/lcm.log"):
        if not (out / f).exists():
            raise UserError(f"{out / f} missing: not a finished link soak folder")
    fig = json.loads((out / "soak.json").read_text())
    truth = read_truth(out / "truth.csv")
    rec = load_recorded_run(out / "log", "lcm")
    entry = fig.get("gain_entry_index", 0)
    tick_hz = fig.get("tick_rate_hz", 1000)
    frm = fig.get("settle_from_fw_s", fig["armed_at_fw_s"] + 2.0)
    t_err, err_h, err_a = estimator_errors(rec, truth, load_gainset(gains), entry, frm, tick_hz)
    fig.setdefault("h_bound_mm", 1.0)
    fig.setdefault("alpha_bound_deg", 0.5)
    return plot_soak(out, fig, t_err, err_h, err_a, truth)


def soak_link(a) -> int:
    fw_bin = FW_BINS[a.numeric]
    if not fw_bin.exists():
        raise UserError(f"{fw_bin.relative_to(REPO)} missing: make fw-host")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    run_dir = out / "log"
    for f in ("lcm.log", "telemetry.rrd", "summary.json"):
        (run_dir / f).unlink(missing_ok=True)
    growth_bound = 8192 if a.rss_growth_kib is None else a.rss_growth_kib
    gs = load_gainset(a.gains)
    (out / "rig.key").unlink(missing_ok=True)  # a throwaway key per run (keygen never overwrites)
    key = make_key(out / "rig.key")
    _, rig_txt = write_rig_files(DEFAULT_MODEL, out)
    rel = a.release_at
    gusts = gust_plan(a)
    argv = [
        fw_bin,
        "--model",
        DEFAULT_MODEL,
        "--rig",
        rig_txt,
        "--key-file",
        key,
        "--realtime",
        "--speed",
        a.speed,
        "--ic",
        "0.005,0",
        "--release-at",
        rel,
        "--noise",
        "0.5,0.5",
        "--seed",
        7,
        "--truth",
        out / "truth.csv",
    ] + (["--flow-control"] if a.flow_control else [])
    for g in gusts:
        argv += ["--gust", f"{rel + g['t_s']:.3f}:{g['duration_s']}:{g['peak_mps']}"]
    net = Net()
    procs: dict[str, Proc] = {}
    rss: dict[str, list[int]] = {"firmware": [], "bridge": [], "logger": []}
    anon: dict[str, list[int]] = {"firmware": [], "bridge": [], "logger": []}
    rss_t: list[float] = []  # wall seconds since the start, one per sampling round
    fails: list[str] = []
    t_wall0 = time.monotonic()
    op = None
    try:
        # Everything in Python starts before the firmware, whose clock runs from its start:
        # the release comes at a fixed firmware time, and the imports of a bridge, a logger and
        # a verb each take seconds on a loaded machine. The verbs run in one operator process.
        procs["logger"] = lg = Proc(
            net, [PY, "-m", "aeroctl.ops.cli", "log", "--receiver", "c", "--out", run_dir], out / "logger.log"
        )
        lg.wait_for(r"log: +\d", 180)
        link = out / "link"
        procs["bridge"] = br = start_bridge_waiting(net, link, key, out / "bridge.log")
        op = Operator(net, key)
        procs["firmware"] = fw = Proc(net, argv, out / "fw.log")
        plug(link, fw.wait_for(r"link: (\S+)").group(1), br)
        _verb(op, "upload", "--gains", a.gains)
        _verb(op, "airspeed", a.speed)
        if a.decimation:
            _verb(op, "telemetry", "--every", a.decimation)
        st = _status(op)
        if _fw_time(st) >= rel:
            raise UserError(
                f"upload took until firmware time {_fw_time(st):.1f} s, after the release at {rel} s: "
                "raise --release-at"
            )
        while _fw_time(st := _status(op)) < rel + 0.05:
            time.sleep(0.05)
        _verb(op, "arm", "--gains", a.gains)
        armed_at = _fw_time(_status(op))
        end_at = rel + a.duration
        print(f"soak: armed at firmware time {armed_at:.2f} s; running to {end_at:.0f} s", flush=True)
        next_print = time.monotonic() + 60
        while True:
            rss_t.append(round(time.monotonic() - t_wall0, 1))
            for name, p in procs.items():
                if p.p.poll() is not None:
                    raise UserError(
                        f"{name} exited {p.p.returncode} at wall {time.monotonic() - t_wall0:.0f} s: "
                        f"{p.text().strip()[-300:]}"
                    )
                r_k, a_k = rss_kib(p.p.pid), rss_kib(p.p.pid, "RssAnon")
                if r_k is not None and a_k is not None:
                    rss[name].append(r_k)
                    anon[name].append(a_k)
            # the firmware runs at the wall clock: near the end ask its status every second
            near_end = time.monotonic() - t_wall0 > end_at - 5
            if time.monotonic() >= next_print or near_end:
                st = _status(op)
                if time.monotonic() >= next_print:
                    next_print = time.monotonic() + 60
                    print(
                        f"soak: firmware time {_fw_time(st):7.1f} s, state {st['state']}, "
                        f"RSS bridge {rss['bridge'][-1]} KiB logger {rss['logger'][-1]} KiB",
                        flush=True,
                    )
                if st["state"] != "armed" or _fw_time(st) >= end_at:
                    break
            time.sleep(1.0)
        final = _status(op)
        if lg.stop(timeout_s=300) != 0:
            fails.append(f"logger exited {lg.p.returncode}: {lg.text().strip()[-200:]}")
    finally:
        if op is not None:
            op.close()
        for name in ("logger", "bridge", "firmware"):
            if name in procs:
                procs[name].stop(timeout_s=60)
        net.close()
    wall = time.monotonic() - t_wall0

    # --- judge from the recording ---------------------------------------------------------
    rec = load_recorded_run(run_dir, "lcm")
    ticks = np.asarray(rec["tick"], dtype=np.int64)
    t_fw = ticks / final["tick_rate_hz"]
    armed = t_fw >= armed_at + 0.05
    # continuity at one decimation from the arming on (the telemetry verb came before it);
    # the truth comparison below covers the whole logged span whatever the decimation
    g = tick_gaps(ticks[armed])
    if g["gaps"] or g["restarts"] or g["irregular_steps"] or not g["frames"]:
        fails.append(f"telemetry: LCM log after arming {g}")
    truth = read_truth(out / "truth.csv")
    in_span = truth[(truth["tick"] >= ticks[0]) & (truth["tick"] <= ticks[-1])]
    missing = np.setdiff1d(in_span["tick"], ticks)
    if len(missing):
        fails.append(
            f"telemetry: {len(missing)} frames the firmware produced are not in the LCM log "
            f"(first at tick {missing[0]})"
        )
    sc = read_rrd_scalars(run_dir / "telemetry.rrd")
    rrd_ticks = np.sort(np.rint(sc["link/tick"][1]).astype(np.int64)) if "link/tick" in sc else np.zeros(0, np.int64)
    if not np.array_equal(rrd_ticks, np.sort(ticks)):
        fails.append(f"telemetry: rrd has {len(rrd_ticks)} frames, LCM log {len(ticks)}")
    summary = json.loads((run_dir / "summary.json").read_text())

    ss = np.asarray(rec["safety_state"])
    if final["state"] != "armed" or np.any(ss[armed] != 1):
        first = int(np.argmax(ss[armed] != 1)) if np.any(ss[armed] != 1) else None
        fails.append(
            f"left the armed state (final {final['state']}, trip reason {final['trip_reason']}"
            + (f", first at tick {ticks[armed][first]}" if first is not None else "")
            + ")"
        )
    t_err, err_h, err_a = estimator_errors(
        rec, truth, gs, final["gain_entry_index"], armed_at + a.settle_s, final["tick_rate_hz"]
    )
    max_h, max_a = estimator_check(a, err_h, err_a, fails)
    h_true = np.asarray(truth["h_m"])
    max_abs_h = float(np.max(np.abs(h_true))) if len(h_true) else math.nan
    max_abs_a = float(np.max(np.abs(truth["alpha_rad"]))) if len(h_true) else math.nan

    growth = {k: rss_growth(v) for k, v in rss.items()}
    anon_growth = {k: rss_growth(v) for k, v in anon.items()}
    for k, v in anon_growth.items():  # the bound is on the heap; the resident set is reported
        if v is not None and v > growth_bound:
            fails.append(f"memory: {k} heap (RssAnon) grew {v} KiB after the first tenth (bound {growth_bound})")
    last = {
        k: (int(np.asarray(rec[k])[-1]) if len(ticks) else None)
        for k in ("frames_dropped_count", "crc_error_count", "tick_overrun_count", "auth_failure_count")
    }
    # nothing but the operator's valid commands went up: any rx error or auth failure is a fault,
    # and the host build reports no overruns in real time (F9), so any count is one too
    link_errors = {k: v for k, v in last.items() if v}
    if link_errors:
        fails.append(f"link: firmware error counters not zero at the end: {link_errors}")
    tx_dropped = int(np.count_nonzero(np.asarray(rec["error_bits"]).astype(np.int64) & LINK_BIT_TX_DROPPED))
    if tx_dropped:
        fails.append(f"link: {tx_dropped} frames carry the tx_dropped bit (the firmware's outbox overflowed)")
    fig = {
        "via": "link",
        "numeric": a.numeric,
        "duration_s": a.duration,
        "h_bound_mm": a.h_bound_m * 1e3,
        "alpha_bound_deg": math.degrees(a.alpha_bound_rad),
        "speed_mps": a.speed,
        "gains": gs.name,
        "gusts": len(gusts),
        "armed_at_fw_s": round(armed_at, 3),
        "final_fw_s": round(_fw_time(final), 3),
        "final_state": final["state"],
        "records": int(len(ticks)),
        "telemetry": g,
        "truth_frames_in_span": int(len(in_span)),
        "frames_missing": int(len(missing)),
        "rrd_frames": int(len(rrd_ticks)),
        "logger_summary": {
            k: summary.get(k)
            for k in (
                "duration_s",
                "telemetry",
                "decode_errors",
                "firmware_rx_frames_dropped",
                "firmware_auth_failures",
            )
        },
        "firmware_counters_last": last,
        "frames_tx_dropped_bit": tx_dropped,
        "max_abs_h_m": max_abs_h,
        "max_abs_alpha_deg": math.degrees(max_abs_a),
        "estimator_max_err_h_m": max_h,
        "estimator_max_err_alpha_rad": max_a,
        "estimator_frames": int(len(t_err)),
        "gain_entry_index": final["gain_entry_index"],
        "settle_from_fw_s": armed_at + a.settle_s,
        "tick_rate_hz": final["tick_rate_hz"],
        "rss_max_kib": {k: (max(v) if v else None) for k, v in rss.items()},
        "rss_samples": len(rss["bridge"]),
        "rss_growth_kib": growth,
        "anon_growth_kib": anon_growth,
        "rss_growth_bound_kib": growth_bound,
        "anon_max_kib": {k: (max(v) if v else None) for k, v in anon.items()},
        "rss_series": {"t_s": rss_t[: len(rss["bridge"])], **rss},
        "anon_series": {"t_s": rss_t[: len(anon["bridge"])], **anon},
        "lcm_log_bytes": (run_dir / "lcm.log").stat().st_size,
        "rrd_bytes": (run_dir / "telemetry.rrd").stat().st_size,
        "wall_s": round(wall, 1),
        "failures": fails,
    }
    (out / "soak.json").write_text(json.dumps(fig, indent=1) + "\n")
    plot_soak(out, fig, t_err, err_h, err_a, truth)
    print(
        f"soak (link): {a.duration:g} s simulated in {wall:.0f} s wall, {len(ticks)} frames logged, "
        f"{g['gaps']} gaps, {len(missing)} missing, final {final['state']}, estimator max err h "
        f"{max_h * 1e3:.3f} mm alpha {math.degrees(max_a):.3f} deg, heap growth bridge {anon_growth['bridge']} KiB "
        f"logger {anon_growth['logger']} KiB firmware {anon_growth['firmware']} KiB (RSS {growth['logger']} KiB logger); {'FAIL' if fails else 'ok'} "
        f"({out / 'soak.json'})"
    )
    for f in fails:
        print(f"soak: FAIL: {f}")
    return 1 if fails else 0


def plot_soak(out: Path, fig: dict, t_err, err_h, err_a, truth) -> Path:
    """out/soak.png: the true motion over the run, the estimator's output error against its
    bounds, and each process's resident set (what the checks judged, to look at)."""
    from aeroctl.plots import _plt

    plt = _plt()
    f, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=False)
    step = max(1, len(truth) // 20000)
    tt = np.asarray(truth["t_s"])[::step]
    ax[0].plot(tt, np.asarray(truth["h_m"])[::step] * 1e3, lw=0.5, label="h [mm]")
    ax[0].plot(tt, np.degrees(np.asarray(truth["alpha_rad"]))[::step], lw=0.5, label="alpha [deg]")
    ax[0].set_ylabel("true motion")
    ax[0].set_xlabel("firmware time [s]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(
        f"soak through the link: {fig['duration_s']:g} s at {fig['speed_mps']:g} m/s, {fig['gusts']} gust(s), "
        f"{fig['records']} frames, {fig['frames_missing']} missing, final {fig['final_state']}",
        fontsize=9,
    )
    s2 = max(1, len(t_err) // 20000)
    ax[1].plot(t_err[::s2], np.asarray(err_h)[::s2] * 1e3, lw=0.5, label="|C x^ - h| [mm]")
    ax[1].plot(t_err[::s2], np.degrees(np.asarray(err_a))[::s2], lw=0.5, label="|C x^ - alpha| [deg]")
    ax[1].axhline(fig.get("h_bound_mm", 1.0), color="C0", ls="--", lw=0.8)
    ax[1].axhline(fig.get("alpha_bound_deg", 0.5), color="C1", ls="--", lw=0.8)
    ax[1].set_ylabel("estimator error")
    ax[1].set_xlabel("firmware time [s]")
    ax[1].legend(loc="upper right", fontsize=8)
    ser, aser = fig.get("rss_series") or {}, fig.get("anon_series") or {}
    for i, name in enumerate(("bridge", "logger", "firmware")):
        v, a = ser.get(name) or [], aser.get(name) or []
        if a:
            ax[2].plot(
                np.asarray(aser["t_s"][: len(a)]) / 60,
                (np.asarray(a) - a[0]) / 1024,
                color=f"C{i}",
                label=f"{name} heap (from {a[0] / 1024:.0f} MiB)",
            )
        if v:
            ax[2].plot(
                np.asarray(ser["t_s"][: len(v)]) / 60,
                (np.asarray(v) - v[0]) / 1024,
                color=f"C{i}",
                ls=":",
                label=f"{name} RSS (from {v[0] / 1024:.0f} MiB)",
            )
    if not ser and not aser:
        g = fig.get("rss_growth_kib") or {}
        ax[2].text(
            0.5,
            0.5,
            "no memory series in this soak.json (a run before they were saved); RSS growth "
            + ", ".join(f"{k} {v} KiB" for k, v in g.items()),
            ha="center",
            va="center",
            transform=ax[2].transAxes,
            fontsize=8,
        )
    ax[2].axhline(fig["rss_growth_bound_kib"] / 1024, color="k", ls="--", lw=0.8, label="heap growth bound")
    ax[2].set_ylabel("memory growth [MiB]")
    ax[2].set_xlabel("wall time [min]")
    ax[2].legend(loc="upper left", fontsize=8)
    f.tight_layout()
    path = out / "soak.png"
    f.savefig(path, dpi=110)
    plt.close(f)
    return path
