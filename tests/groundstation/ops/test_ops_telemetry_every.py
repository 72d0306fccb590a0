"""`aeroctl telemetry --every N` through the bridge with the logger recording: the log summary
counts no gaps when none were lost. The firmware host build runs with ``--flow-control`` (it
waits for the bridge instead of dropping frames), so every frame it sends reaches the logger;
the summary used to take the run's most common step as the rate and count each step of the
new rate as a lost frame (hundreds with --every 20 after the default 10).

Fails (never skips) when the firmware host build is missing."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from ops_harness import HOST_RIG_ARGS, PY, Net, Proc, aeroctl, make_key, start_bridge, start_real_fw

pytestmark = pytest.mark.realtime


def _tick(net, key) -> int:
    r = aeroctl(net, "status", "--json", key_file=key)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)["tick"]


def _run_ticks(net, key, seconds: float) -> None:
    """Wait for the firmware to run `seconds` of its own ticks (it may lag the wall clock)."""
    end_tick = _tick(net, key) + seconds * 1000
    deadline = time.monotonic() + 300
    while _tick(net, key) < end_tick:
        assert time.monotonic() < deadline, f"the firmware did not run {seconds} s of ticks in 300 s"
        time.sleep(0.2)


def test_telemetry_every_n_logs_no_false_gaps(tmp_path):
    from aeroctl.ops.runlog import load_recorded_run

    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    run = tmp_path / "run"
    try:
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", (*HOST_RIG_ARGS, "--flow-control"))
        procs.append(fw)
        br = start_bridge(net, pty, key, tmp_path / "bridge.log")
        procs.append(br)
        lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", run], tmp_path / "log.log")
        procs.append(lg)
        lg.wait_for(r"log: +\d", 120)
        _run_ticks(net, key, 4.0)  # the default rate (every 10 ticks): 400 frames
        r = aeroctl(net, "telemetry", "--every", "20", key_file=key)
        assert r.returncode == 0, r.stderr
        _run_ticks(net, key, 3.0)  # 150 frames at 20
        r = aeroctl(net, "telemetry", "--every", "7", key_file=key)
        assert r.returncode == 0, r.stderr
        _run_ticks(net, key, 1.0)
        assert lg.stop(timeout_s=60) == 0, lg.text()
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()
    s = json.loads((run / "summary.json").read_text())["telemetry"]
    ticks = np.asarray(load_recorded_run(run, "lcm")["tick"], dtype=np.int64)
    steps = set(np.diff(ticks).tolist())
    assert {10, 20, 7} <= steps, sorted(steps)[:20]  # the run saw all three rates
    assert (s["gaps"], s["missing_frames"], s["irregular_steps"], s["restarts"]) == (0, 0, 0, 0), s
    assert s["decimation_ticks"] == 7 and s["frames"] == len(ticks), s
