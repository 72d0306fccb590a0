"""Frames the firmware wrote before the bridge opened the port are a past moment: the bridge
discards them (and says how many bytes) instead of publishing them as new telemetry."""

from __future__ import annotations

import time

import numpy as np

import pytest

from ops_harness import HOST_RIG_ARGS, PY, Proc, private_rig_net, start_bridge, start_real_fw

pytestmark = pytest.mark.realtime


def test_bridge_does_not_publish_frames_buffered_before_it_connected(tmp_path):
    with private_rig_net(tmp_path) as (net, key, procs):
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", HOST_RIG_ARGS)
        procs.append(fw)
        lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", tmp_path / "run"], tmp_path / "log.log")
        procs.append(lg)
        lg.wait_for(r"log: +\d", 120)
        time.sleep(3.0)  # nobody reads the pty: its buffer fills with the first frames
        br = start_bridge(net, pty, key, tmp_path / "bridge.log")
        procs.append(br)
        m = br.wait_for(r"discarded (\d+) bytes \S+ had buffered before the bridge opened it", 10)
        assert int(m.group(1)) > 1000, m.group(0)
        lg.wait_for(r"\d+ telemetry, tick \d+", 30)
        time.sleep(1.0)
        assert lg.stop(timeout_s=60) == 0, lg.text()
    from aeroctl.ops.runlog import load_recorded_run

    tick = np.asarray(load_recorded_run(tmp_path / "run", "lcm")["tick"])
    # the pty had kept the frames of the first ~0.3 s; the first published one is from the
    # moment the bridge connected (3 s and more after the logger started)
    assert tick[0] > 2500, tick[:5]
    assert np.all(np.diff(tick) > 0)
