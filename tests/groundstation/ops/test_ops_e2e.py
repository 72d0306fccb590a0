"""End to end, no hardware: build/host/aeroctl-fw (plant linked in, link on a pty, real-time
pacing), aeroctl bridge on that pty, LCM in a private network namespace. Upload the paper gain
set, arm, set 16 m/s, release the wing from 0.01 m plunge, log; then judge from the recorded
LCM log and .rrd alone. Then the bad paths against the real firmware: upload while armed,
forged and replayed commands on the bus.

Fails (never skips) when the firmware host build is missing.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest
from ops_harness import PY, REPO, Net, Operator, Proc, make_key, plug, require_fw, run_py, start_bridge_waiting

# The 19.06 m/s design with plunge normalised by 0.02 m: the paper's own weights saturate the
# servo from a 10 mm release and trip at stall (README, Findings), so the e2e run uses this set.
pytestmark = pytest.mark.realtime


PAPER = REPO / "gains" / "sets" / "u19p06-h20.toml"
SCHED = REPO / "gains" / "sets" / "schedule-1-37.toml"
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
RIG = REPO / "build" / "gen" / "rig_config.txt"
RELEASE_S = 12.0  # upload, airspeed and arm --on-release before it, on a loaded machine too
AFTER_S = 8.0


def _forged(key_hex: str, copies: int) -> str:
    return f"""
import time
from aeroctl.link import Signer, load_channels, new_message, signed_body
from aeroctl.ops.bus import open_lcm
ch = load_channels().get("AEROCTL_COMMAND")
m = new_message("command_t"); m.op = type(m).OP_STATUS; m.seq = 777; m.utime = 1
body = signed_body(ch, m.encode(), Signer(bytes.fromhex("{key_hex}")))
lc = open_lcm(None)
for _ in range({copies}):
    lc.publish(ch.name, body); time.sleep(0.3)
"""


def _t(st: dict) -> float:
    """Firmware time: its tick over its tick rate (the host build paced to a loaded PC's wall
    clock falls behind it: uptime is wall time, the loop's time is the tick)."""
    return st["tick"] / st["tick_rate_hz"]


def _status(op) -> dict:
    r = op.run("status", "--json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_e2e_upload_arm_log_decay(tmp_path):
    fw_bin = require_fw()
    assert RIG.exists(), f"{RIG.relative_to(REPO)} missing (make rig-header)"
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    op = None
    try:
        # The logger, the bridge (waiting for the link) and the operator's verbs (one process,
        # verbs in process) pay their imports before the firmware starts: its clock runs from
        # its start towards the release, and each import takes seconds on a loaded machine.
        run = tmp_path / "run"
        lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", run], tmp_path / "log.log")
        procs.append(lg)
        lg.wait_for(r"log: +\d", 180)
        link = tmp_path / "link"
        br = start_bridge_waiting(net, link, key, tmp_path / "bridge.log")
        procs.append(br)
        op = Operator(net, key)
        fw = Proc(
            net,
            [
                fw_bin,
                "--model",
                MODEL,
                "--rig",
                RIG,
                "--key-file",
                key,
                "--realtime",
                "--speed",
                "16",
                "--ic",
                "0.01,0",
                "--release-at",
                str(RELEASE_S),
                "--flow-control",
            ],
            tmp_path / "fw.log",
        )
        procs.append(fw)
        plug(link, fw.wait_for(r"link: (\S+)").group(1), br)

        r = op.run("upload", "--gains", PAPER)
        assert r.returncode == 0, r.stderr
        r = op.run("airspeed", "16")  # first: arming needs a covered airspeed
        assert r.returncode == 0, r.stderr
        # Experiment B (groundstation/README.md): arm on release, sent while the hand holds the
        # wing; the firmware arms itself on the first tick the wing moves, however late or
        # loaded this machine is. The host build may run slower than the wall clock: go by
        # its ticks.
        r = op.run("arm", "--on-release", "--gains", PAPER)
        assert r.returncode == 0, r.stderr
        st = _status(op)
        assert _t(st) < RELEASE_S, f"arm on release sent only at {_t(st):.1f} s"
        assert st["state"] == "disarmed" and st["arm_on_release"] in ("waiting", "held"), st
        end = time.monotonic() + 300
        while (st := _status(op))["state"] != "armed":
            assert time.monotonic() < end and st["state"] == "disarmed", st
            time.sleep(0.1)
        assert st["arm_on_release"] == "armed", st
        armed_at = RELEASE_S

        # bad path: upload while armed is refused, the paper set stays active
        r = op.run("upload", "--gains", SCHED)
        assert r.returncode == 3 and "bad_state" in r.stderr, r.stderr

        # forged (wrong key) and replayed commands on the bus: refused and counted
        r = run_py(net, _forged(os.urandom(32).hex(), 2))
        assert r.returncode == 0, r.stderr
        from aeroctl.link import load_key

        r = run_py(net, _forged(load_key(key).hex(), 3))
        assert r.returncode == 0, r.stderr

        end = time.monotonic() + 300
        while _t(st := _status(op)) < RELEASE_S + AFTER_S:
            assert time.monotonic() < end, f"firmware too slow: {_t(st):.1f} s simulated"
            time.sleep(0.5)
        assert lg.stop(timeout_s=120) == 0, lg.text()
    finally:
        if op is not None:
            op.close()
        for p in reversed(procs):
            p.stop()
        net.close()

    from aeroctl.gainset import load_gainset
    from aeroctl.ops.logger import tick_gaps
    from aeroctl.ops.runlog import load_recorded_run
    from aeroctl.rrd import read_rrd_scalars

    paper = load_gainset(PAPER).set_hash().hex()
    assert st["gain_set_hash"] == paper and st["state"] == "armed", json.dumps(st)
    assert st["counters"]["auth_failures"] >= 4  # 2 forged + 2 replayed copies

    # from the recording alone
    s = json.loads((run / "summary.json").read_text())
    assert s["gain_set_hash"] == paper, s
    rec = load_recorded_run(run, "lcm")
    g = tick_gaps(rec["tick"])
    assert g["gaps"] == 0 and g["restarts"] == 0 and g["irregular_steps"] == 0, g
    assert g["frames"] >= 0.9 * (RELEASE_S + AFTER_S - armed_at) * st["tick_rate_hz"] / g["decimation_ticks"]
    sc = read_rrd_scalars(run / "telemetry.rrd")
    tick_rrd = np.sort(sc["link/tick"][1])
    assert np.array_equal(tick_rrd, np.sort(rec["tick"]).astype(float))
    assert tick_gaps(tick_rrd.astype(np.int64))["gaps"] == 0

    t, h = rec["t_s"], rec["h_m"]
    held = (t > RELEASE_S - 1.0) & (t < RELEASE_S - 0.1)
    assert held.any() and abs(np.median(h[held]) - 0.01) < 2e-3, "wing not held at 0.01 m before release"
    late = t > RELEASE_S + AFTER_S - 1.0
    assert late.any() and np.max(np.abs(h[late])) < 0.3 * 0.01, "motion did not decay"
    assert np.all(rec["safety_state"][t > armed_at + 0.1] == 1), "controller left the armed state"
    first = t[rec["safety_state"] == 1].min()
    assert RELEASE_S <= first < RELEASE_S + 0.05, f"armed at {first:.3f} s, released at {RELEASE_S} s"
