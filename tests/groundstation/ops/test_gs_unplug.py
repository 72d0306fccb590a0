"""The serial device unplugged and replugged under a running bridge and logger.

The real firmware host build, ARMED, behind tests/groundstation/ops/pty_proxy.py, which gives the bridge a
stable symlink (as a udev rule would) and on SIGUSR1 removes it and hangs up the bridge's pty
(reads fail with EIO), on SIGUSR2 makes a new pty behind the same symlink. The firmware keeps
running; without the bridge's heartbeat it trips (heartbeat) within 0.5 s, which is correct.

Expected: the bridge stays up, says once that the device is gone and once that it is back,
drops (and counts) the commands sent while it is gone instead of delivering them after the
replug, and publishes again; the logger records the outage as one tick gap and nothing else
(no restart, no irregular step); after the replug the status shows the heartbeat trip.
"""

from __future__ import annotations

import json
import re
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from aeroctl.link import wire_const  # noqa: E402
from ops_harness import PY, REPO, Net, Proc, aeroctl, make_key, require_fw, start_real_fw  # noqa: E402

pytestmark = pytest.mark.realtime


HOLDS = REPO / "gains" / "sets" / "u19p06-h20.toml"
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
RIG = REPO / "build" / "gen" / "rig_config.txt"
PROXY = Path(__file__).with_name("pty_proxy.py")
UNPLUGGED_S = 3.0
TRIP_HEARTBEAT = wire_const("status_t", "TRIP_HEARTBEAT")  # protocol/status_t.lcm


def _status(net, key) -> dict:
    r = aeroctl(net, "status", "--json", key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_unplug_replug_under_bridge_and_logger(tmp_path):
    require_fw()
    assert RIG.exists(), f"{RIG.relative_to(REPO)} missing (make rig-header)"
    from aeroctl.gainset import load_gainset
    from aeroctl.ops.logger import tick_gaps
    from aeroctl.ops.runlog import load_recorded_run

    net = Net()
    key = make_key(tmp_path / "rig.key")
    tty = tmp_path / "ttyAEROCTL"
    procs = []
    try:
        fw, pty = start_real_fw(
            net, key, tmp_path / "fw.log", ["--model", MODEL, "--rig", RIG, "--speed", "16", "--release-at", "0.5"]
        )
        procs.append(fw)
        px = Proc(net, [PY, PROXY, "--fw-pty", pty, "--symlink", tty], tmp_path / "proxy.log")
        procs.append(px)
        px.wait_for("link: ")
        br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", tty], tmp_path / "bridge.log", key_file=key)
        procs.append(br)
        br.wait_for("connected to")
        run = tmp_path / "run"
        lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", run], tmp_path / "log.log")
        procs.append(lg)
        lg.wait_for(r"log: +\d", 120)
        for verb in (["upload", "--gains", HOLDS], ["airspeed", "16"], ["arm", "--gains", HOLDS]):
            r = aeroctl(net, *verb, key_file=key, timeout_s=60)
            assert r.returncode == 0, (verb, r.stderr)
        time.sleep(0.3)
        st = _status(net, key)
        assert st["state"] == "armed", f"not armed before the unplug: {json.dumps(st)}"

        px.p.send_signal(signal.SIGUSR1)
        px.wait_for("proxy: unplugged")
        br.wait_for(r"lost \S+ .*device gone", 10)
        # a command while the device is gone: no answer (exit 4), and it must not reach the
        # firmware after the replug (a DISARM would clear the heartbeat trip asserted below)
        r = aeroctl(net, "disarm", "--timeout", "0.4", "--retries", "1", key_file=key, timeout_s=60)
        assert r.returncode == 4 and "Traceback" not in r.stderr, r.stderr
        time.sleep(UNPLUGGED_S)
        assert br.p.poll() is None, "the bridge died while the device was gone"
        px.p.send_signal(signal.SIGUSR2)
        px.wait_for("proxy: replugged")
        m = br.wait_for(r"reconnected to \S+: back after ([\d.]+) s; (\d+) command frames? dropped", 10)
        assert float(m.group(1)) >= UNPLUGGED_S and int(m.group(2)) >= 2, m.group(0)  # 2 tries of DISARM

        st = _status(net, key)  # answered again through the same bridge
        assert st["state"] == "fault" and st["trip_reason"] == "heartbeat", st
        assert st["gain_set_hash"] == load_gainset(HOLDS).set_hash().hex()
        time.sleep(1.0)
        assert lg.stop(timeout_s=60) == 0, lg.text()
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()

    log = br.text()
    # once gone, once back, nothing else about the device (no flood while it was gone)
    assert len(re.findall(r"device gone", log)) == 1, log
    assert len(re.findall(r"reconnected to", log)) == 1, log
    assert "waiting for" not in log, log
    m = re.search(r"stopped: .*disconnected (\d+).*reconnects (\d+)", log)
    assert m and int(m.group(1)) >= 2 and int(m.group(2)) == 1, log

    s = json.loads((run / "summary.json").read_text())
    g = s["telemetry"]
    assert g["gaps"] == 1 and g["restarts"] == 0 and g["irregular_steps"] == 0, g
    rate = st["tick_rate_hz"] / g["decimation_ticks"]  # telemetry frames per firmware second
    # the gap covers the outage (the firmware may run slower than the wall clock when loaded)
    assert g["missing_frames"] >= 0.5 * UNPLUGGED_S * rate, g
    rec = load_recorded_run(run, "lcm")
    assert tick_gaps(rec["tick"]) == g
    # telemetry resumed after the gap, showing the trip
    assert rec["safety_state"][-1] == 2 and rec["trip_reason"][-1] == TRIP_HEARTBEAT
