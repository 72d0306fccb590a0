#!/usr/bin/env python3
"""Soak: a long closed-loop run at 20 m/s with gusts and encoder noise, judged from what was logged.

Two ways to run it (``--via``):
  link    (``make soak``) the firmware host build ``aeroctl-fw`` paced to the wall clock on a
          pty, ``aeroctl bridge`` on it, ``aeroctl log`` recording the bus into an LCM log and
          a rerun recording, ``aeroctl upload/airspeed/arm`` as an operator would; LCM in a
          private network namespace when root (else a local-only multicast URL). One simulated
          hour takes one hour.
  runner  (``make soak-runner``) the lockstep runner (firmware core + hostsim in one process),
          about 20 s for the hour on a quiet machine.
Default: one simulated hour, schedule-servo-1-37 gains, 5 mm release, 0.5-count encoder noise and 16
gusts spread over the run. Checks:
  * no lost telemetry: the tick counter advances by exactly the decimation every record; on the
    link every frame the firmware produced (its --truth file has one line per frame) between
    the first and the last logged one is in the LCM log, and the rrd holds the same ticks
  * the run stays armed (no trip) and does not diverge
  * bounded memory: each process's memory at the end is within --rss-growth-kib of the
    largest seen in the first tenth of the run (sampled from /proc): the runner's resident
    set; on the link the heap (RssAnon) of firmware, bridge and logger, their resident set
    reported beside it (shared-library pages enter it the first time a code path runs)
  * the estimator tracks the truth: the estimated outputs C x^ (x^[k+1|k], the entry in use)
    stay within --h-bound-m / --alpha-bound-rad of the true plant h, alpha after --settle-s
Writes DIR/soak.json and prints one summary line; exit 1 (with one line per failed check) or 0.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "groundstation"))

import numpy as np  # noqa: E402

from aeroctl.analysis import classify  # noqa: E402
from aeroctl.errors import UserError  # noqa: E402
from aeroctl.gainset import load_gainset  # noqa: E402
from aeroctl.rigcodegen import write_rig_files  # noqa: E402
from aeroctl.runfile import read_run  # noqa: E402
from aeroctl.simrun import SCHEDULE_GAINS, Scenario, ensure_runner, runner_args, write_runner_gains  # noqa: E402


def rss_kib(pid: int, field: str = "VmRSS") -> int | None:
    """A memory figure of /proc/PID/status in KiB: VmRSS (resident set) or RssAnon (its private
    anonymous part: the heap, what a leak grows; file-backed pages of shared libraries enter the
    resident set when a code path first runs, which is no leak)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, ValueError):
        return None
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="soak",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:]),
    )
    ap.add_argument(
        "--via",
        choices=("link", "runner"),
        default="runner",
        help="link: aeroctl-fw + bridge + logger in real time; runner: lockstep (default)",
    )
    ap.add_argument(
        "--numeric", choices=("float", "fixed"), default="float", help="firmware build: float or fixed-point (float)"
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=3600.0,
        metavar="S",
        help="simulated seconds after the release (3600; on the link also wall seconds)",
    )
    ap.add_argument("--out", default=None, help="output folder (build/reliability/soak-link or soak)")
    ap.add_argument("--speed", type=float, default=20.0, metavar="U", help="tunnel airspeed [m/s] (20)")
    ap.add_argument(
        "--gains", default=str(SCHEDULE_GAINS), metavar="FILE", help="gain set (gains/sets/schedule-servo-1-37.toml)"
    )
    ap.add_argument(
        "--decimation",
        type=int,
        default=None,
        metavar="N",
        help="telemetry every N ticks (runner: 100; link: the firmware's default, 10)",
    )
    ap.add_argument("--gusts", type=int, default=16, metavar="N", help="gusts over the run (16, at most 16)")
    ap.add_argument("--gust-peak", type=float, default=2.0, metavar="MPS", help="gust peak [m/s] (2)")
    ap.add_argument(
        "--h-bound-m", type=float, default=1.0e-3, metavar="M", help="estimator bound on |C x^ - h| [m] (0.001)"
    )
    ap.add_argument(
        "--alpha-bound-rad",
        type=float,
        default=math.radians(0.5),
        metavar="RAD",
        help="estimator bound on |C x^ - alpha| [rad] (0.5 deg)",
    )
    ap.add_argument(
        "--settle-s",
        type=float,
        default=2.0,
        metavar="S",
        help="the estimator is judged from this long after the release/arming (2)",
    )
    ap.add_argument(
        "--rss-growth-kib",
        type=int,
        default=None,
        metavar="KIB",
        help="allowed growth of each process's RSS after the first tenth (runner 1024, link 8192)",
    )
    ap.add_argument(
        "--flow-control",
        action="store_true",
        help="link: the firmware waits for the bridge instead of dropping frames when it falls "
        "behind (aeroctl-fw --flow-control): the run then judges the ground station's chain "
        "alone, and firmware time may run slower than the wall clock",
    )
    ap.add_argument(
        "--replot", action="store_true", help="link: only draw DIR/soak.png again from a finished soak in --out"
    )
    ap.add_argument(
        "--release-at",
        type=float,
        default=20.0,
        metavar="S",
        help="link: firmware time of the release [s]; upload and airspeed must be done by then (20)",
    )
    a = ap.parse_args(argv)
    if a.out is None:
        a.out = str(REPO / "build" / "reliability" / ("soak-link" if a.via == "link" else "soak"))
    try:
        if not (1.0 <= a.duration <= 86400):
            raise UserError("--duration must be in [1, 86400] s")
        if a.decimation is not None and not (1 <= a.decimation <= 65535):
            raise UserError("--decimation must be in [1, 65535]")
        if not (0 <= a.gusts <= 16):
            raise UserError("--gusts must be in [0, 16]")
        if not (5.0 <= a.release_at <= 600):
            raise UserError("--release-at must be in [5, 600] s")
        if a.via == "link":
            from soak_link import replot, soak_link

            if a.replot:
                print(replot(Path(a.out), a.gains))
                return 0
            return soak_link(a)
        a.decimation = a.decimation or 100
        a.rss_growth_kib = 1024 if a.rss_growth_kib is None else a.rss_growth_kib
        return soak(a)
    except UserError as exc:
        print(f"soak: error: {exc}", file=sys.stderr)
        return 2


def gust_plan(a) -> list[dict]:
    """a.gusts gusts of 2 s, alternating +-a.gust_peak, evenly spread over the run (release = 0)."""
    every = a.duration / (a.gusts + 1)
    return [
        {"t_s": every * (i + 1), "duration_s": 2.0, "peak_mps": a.gust_peak * (1 if i % 2 == 0 else -1)}
        for i in range(a.gusts)
    ]


def output_error(gs, entry, xhat, h, alpha) -> tuple[np.ndarray, np.ndarray]:
    """|C x^ - y| for plunge and pitch, row by row with the C of each row's gain entry (-1: NaN)."""
    entry = np.asarray(entry)
    yhat = np.full((len(entry), 2), np.nan)
    for e in np.unique(entry):
        if e < 0:
            continue
        C = np.asarray(gs.entries[int(e)].C, dtype=float).reshape(2, -1)
        n = min(C.shape[1], xhat.shape[1])
        sel = entry == e
        yhat[sel] = xhat[sel][:, :n] @ C[:, :n].T
    return np.abs(yhat[:, 0] - np.asarray(h)), np.abs(yhat[:, 1] - np.asarray(alpha))


def estimator_check(a, err_h, err_a, fails) -> tuple[float, float]:
    max_h = float(np.max(err_h)) if len(err_h) else 0.0
    max_a = float(np.max(err_a)) if len(err_a) else 0.0
    if np.any(np.isnan(err_h)) or np.any(np.isnan(err_a)) or max_h > a.h_bound_m or max_a > a.alpha_bound_rad:
        fails.append(
            f"estimator: max |h^-h| {max_h:.3g} m (bound {a.h_bound_m}), "
            f"max |a^-a| {max_a:.3g} rad (bound {a.alpha_bound_rad:.3g})"
        )
    return max_h, max_a


def rss_growth(samples: list[int]) -> int | None:
    """Largest RSS minus the largest of the first tenth of the samples (None: too few samples)."""
    if len(samples) < 10:
        return None
    return max(samples) - max(samples[: max(1, len(samples) // 10)])


def soak(a) -> int:
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    gusts = gust_plan(a)
    sc = Scenario(
        name="soak",
        gains=a.gains,
        speed_mps=a.speed,
        ic_h_m=0.005,
        duration_s=a.duration,
        numeric=a.numeric,
        noise_counts=(0.5, 0.5),
        seed=7,
        faults={"gust": gusts},
    )
    sc.validate()
    ensure_runner(sc.numeric)
    gs = load_gainset(sc.gains)
    gains_bin = write_runner_gains(gs, out / "gains.bin")
    _, rig_txt = write_rig_files(sc.model, out)
    args = runner_args(sc, gains_bin, out, rig_txt) + ["--decimation", str(a.decimation)]
    t0 = time.monotonic()
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    samples = []
    while p.poll() is None:
        r = rss_kib(p.pid)
        if r is not None:
            samples.append(r)
        time.sleep(0.2)
    err = p.stderr.read()
    wall = time.monotonic() - t0
    if p.returncode != 0:
        raise UserError(f"runner exited {p.returncode}: {err.strip()[-300:]}")
    run = read_run(out / "run.bin")
    res = classify(run, trip_names=run.meta.get("trip_reasons"))
    fails = []

    ticks = np.asarray(run["tick"], dtype=np.int64)
    want_records = int(round(a.duration * sc.tick_hz / a.decimation))
    gaps = int(np.count_nonzero(np.diff(ticks) != a.decimation))
    if gaps or abs(len(ticks) - want_records) > 1:
        fails.append(f"telemetry: {gaps} tick gaps, {len(ticks)} records for {want_records} expected")
    if res["verdict"] in ("tripped", "diverged"):
        fails.append(f"verdict {res['verdict']} {res.get('tripped')}")

    # estimator: C x^ vs the true outputs, entry by entry
    t = np.asarray(run["t_s"])
    n = run.meta["n_xhat"]
    xhat = np.stack([np.asarray(run[f"xhat_{i}"]) for i in range(n)], axis=1)
    late = t >= a.settle_s
    err_h, err_a = output_error(
        gs, np.asarray(run["entry"])[late], xhat[late], np.asarray(run["h_m"])[late], np.asarray(run["alpha_rad"])[late]
    )
    max_h, max_a = estimator_check(a, err_h, err_a, fails)

    growth = rss_growth(samples)
    if growth is not None and growth > a.rss_growth_kib:
        fails.append(f"memory: runner RSS grew {growth} KiB after the first tenth (bound {a.rss_growth_kib})")

    fig = {
        "duration_s": a.duration,
        "speed_mps": a.speed,
        "numeric": a.numeric,
        "gains": gs.name,
        "decimation": a.decimation,
        "gusts": len(gusts),
        "records": int(len(ticks)),
        "tick_gaps": gaps,
        "verdict": res["verdict"],
        "max_abs_alpha_deg": res["max_abs_alpha_deg"],
        "max_abs_h_m": res["max_abs_h_m"],
        "estimator_max_err_h_m": max_h,
        "estimator_max_err_alpha_rad": max_a,
        "rss_samples": len(samples),
        "rss_max_kib": max(samples) if samples else None,
        "rss_growth_kib": growth,
        "overruns_total": int(run["overruns_total"][-1]),
        "glitches_total": int(run["glitches_total"][-1]),
        "wall_s": round(wall, 1),
        "failures": fails,
    }
    (out / "soak.json").write_text(json.dumps(fig, indent=1) + "\n")
    print(
        f"soak: {a.duration:g} s simulated in {wall:.1f} s wall, {len(ticks)} records, {gaps} gaps, "
        f"verdict {res['verdict']}, estimator max err h {max_h * 1e3:.3f} mm alpha {math.degrees(max_a):.3f} deg, "
        f"RSS growth {growth} KiB; {'FAIL' if fails else 'ok'} ({out / 'soak.json'})"
    )
    for f in fails:
        print(f"soak: FAIL: {f}")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
