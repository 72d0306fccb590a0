"""A bridge that cannot be used against the rig. The real host firmware armed
behind a cable throttled to the board's 921,600 Bd (tests/ops/pty_proxy.py --baud): a process
without the key publishes three 60 kB messages on AEROCTL_GAIN_ENTRY and a burst of 400 junk
commands. Before, the bridge framed them whole and the heartbeat waited behind 2 s of junk: the
rig tripped (heartbeat). Now they are dropped by size, each drop counted and named, and the
rig stays armed with no trip."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
from ops_harness import PY, REPO, Net, Proc, aeroctl, make_key, require_fw, run_py, start_real_fw

pytestmark = pytest.mark.realtime

PROXY = Path(__file__).with_name("pty_proxy.py")
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
RIG = REPO / "build" / "gen" / "rig_config.txt"
HOLDS = REPO / "gains" / "sets" / "schedule-1-37.toml"

FLOOD = """
import os, time
from aeroctl.ops.bus import open_lcm
lc = open_lcm(None)
for _ in range(3):
    lc.publish("AEROCTL_GAIN_ENTRY", os.urandom(60000))
junk = os.urandom(4000)
for _ in range(400):
    lc.publish("AEROCTL_COMMAND", junk)
time.sleep(0.2)
"""


def _status(net, key) -> dict:
    r = aeroctl(net, "status", "--json", key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_junk_floods_on_a_throttled_line_do_not_trip_an_armed_rig(tmp_path):
    require_fw()
    net = Net()
    key = make_key(tmp_path / "rig.key")
    tty = tmp_path / "ttyAEROCTL"
    procs = []
    try:
        fw, pty = start_real_fw(
            net, key, tmp_path / "fw.log", ["--model", MODEL, "--rig", RIG, "--speed", "16", "--release-at", "0.5"]
        )
        procs.append(fw)
        px = Proc(net, [PY, PROXY, "--fw-pty", pty, "--symlink", tty, "--baud", "921600"], tmp_path / "proxy.log")
        procs.append(px)
        px.wait_for("link: ")
        br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", tty], tmp_path / "bridge.log", key_file=key)
        procs.append(br)
        br.wait_for("connected to")
        for verb in (["upload", "--gains", HOLDS], ["airspeed", "16"], ["arm", "--gains", HOLDS]):
            r = aeroctl(net, *verb, key_file=key, timeout_s=120)
            assert r.returncode == 0, (verb, r.stderr)
        time.sleep(0.3)
        assert _status(net, key)["state"] == "armed"
        r = run_py(net, FLOOD, timeout_s=60)
        assert r.returncode == 0, r.stderr
        time.sleep(2.5)  # what was queued has long reached the firmware at 92 kB/s
        st = _status(net, key)
        assert st["state"] == "armed" and st["trip_reason"] == "none", f"the flood tripped the rig: {json.dumps(st)}"
        br.stop()
        log = br.text()
        assert "AEROCTL_GAIN_ENTRY oversize 3" in log, log[-2000:]
        # (the bus itself loses some of a 400-message burst: each one that arrived is counted)
        assert re.search(r"AEROCTL_COMMAND oversize [1-9]\d*", log), log[-2000:]
    finally:
        for p in procs:
            p.stop()
        net.close()
