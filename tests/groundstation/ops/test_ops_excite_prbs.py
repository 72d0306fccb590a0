"""`aeroctl excite prbs` end to end: through the bridge to the firmware host build, which
adds a +-amplitude pseudo-random binary flap sequence with a new bit every 1/--bit-hz s. The
wing starts at rest (no release, tunnel off) and the flap command in the
logged telemetry jumps by the sequence's steps on top of a continuous feedback: only on bit
boundaries, by 2 x amplitude at a flip, for the duration. A bit rate above the tick rate, or 0, is refused by the verb before sending
(exit 2; the firmware would refuse it too, and a refused command trips an armed rig), and the
rig stays armed.

Telemetry every tick is 1000 frames/s through the bridge, more than a loaded machine gives a
Python reader (under load 15 on two cores the bridge fell behind and the firmware's outbox
overflowed: frames flagged tx_dropped, gaps in the log). So the firmware runs with
``--flow-control``: it waits for the bridge instead of dropping, and the wall clock is no
measure of firmware time: the test waits for the firmware's own tick count."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from aeroctl.link import wire_const
from ops_harness import HOST_RIG_ARGS, PY, REPO, Net, Proc, aeroctl, make_key, start_bridge, start_real_fw

pytestmark = pytest.mark.realtime


SET = REPO / "gains" / "sets" / "u19p06-h20.toml"
AMP_DEG, BIT_HZ, DUR_S = 2.0, 20.0, 1.5


def _tick(net, key) -> int:
    r = aeroctl(net, "status", "--json", key_file=key)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)["tick"]


def test_prbs_excitation_through_the_link(tmp_path):
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    try:
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", (*HOST_RIG_ARGS, "--flow-control"))
        procs.append(fw)
        br = start_bridge(net, pty, key, tmp_path / "bridge.log")
        procs.append(br)
        for verb in (
            ["upload", "--gains", SET],
            ["airspeed", "16"],
            ["telemetry", "--every", "1"],
            ["arm", "--gains", SET],
        ):
            r = aeroctl(net, *verb, key_file=key)
            assert r.returncode == 0, r.stderr
        for bad in ("0", "5000"):
            r = aeroctl(net, "excite", "prbs", "--bit-hz", bad, key_file=key)
            assert r.returncode == 2 and "--bit-hz" in r.stderr and "Traceback" not in r.stderr, r.stderr
        r = aeroctl(net, "excite", "sine", "--f0", "600", key_file=key)
        assert r.returncode == 2 and "frequencies" in r.stderr, r.stderr
        lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", tmp_path / "run"], tmp_path / "log.log")
        procs.append(lg)
        lg.wait_for(r"log: +\d", 120)
        r = aeroctl(
            net, "excite", "prbs", "--amplitude-deg", AMP_DEG, "--bit-hz", BIT_HZ, "--duration", DUR_S, key_file=key
        )
        assert r.returncode == 0, r.stderr
        # the sequence started before the ack: wait until the firmware ran past its end
        end_tick = _tick(net, key) + (DUR_S + 0.5) * 1000
        deadline = time.monotonic() + 300
        while _tick(net, key) < end_tick:
            assert time.monotonic() < deadline, "the firmware did not run 2 s of ticks in 300 s"
            time.sleep(0.2)
        assert lg.stop(timeout_s=60) == 0, lg.text()
        udp_drops = net.udp_rcvbuf_errors()
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()

    from aeroctl.ops.runlog import load_recorded_run

    rec = load_recorded_run(tmp_path / "run", "lcm")
    tick, flap = np.asarray(rec["tick"]), np.degrees(np.asarray(rec["flap_cmd_rad"]))
    assert np.all(np.asarray(rec["safety_state"]) == 1), "left the armed state"
    tx_bit = 1 << wire_const("status_t", "ERRBIT_TX_DROPPED")
    flagged = int(np.count_nonzero(np.asarray(rec["error_bits"]).astype(np.int64) & tx_bit))
    assert np.all(np.diff(tick) == 1), (
        f"telemetry every tick expected: gaps at {tick[:-1][np.diff(tick) != 1][:10]}; "
        f"{flagged} frames flagged tx_dropped (the firmware's outbox), "
        f"{udp_drops} datagrams dropped by the kernel (LCM receivers)"
    )
    # The flap command is excitation + feedback; the feedback moves continuously (it reacts to
    # the estimate, which the flap moves), the PRBS jumps: by +-amplitude when it starts and
    # ends, by +-2 amplitude when a bit flips. Jumps happen only on bit boundaries.
    jump = np.diff(flap)
    at = tick[1:][np.abs(jump) > 0.5 * AMP_DEG]
    size = np.abs(jump[np.abs(jump) > 0.5 * AMP_DEG])
    bit = round(1000 / BIT_HZ)
    assert len(at) >= 6, f"only {len(at)} jumps: {at}"
    assert np.all((at[:-1] - at[0]) % bit == 0), at - at[0]
    assert np.allclose(size[1:-1], 2 * AMP_DEG, rtol=0.05), size
    assert math.isclose(size[0], AMP_DEG, rel_tol=0.05) and math.isclose(size[-1], AMP_DEG, rel_tol=0.1), size
    assert abs((at[-1] - at[0]) / 1000 - DUR_S) < 0.01, at[-1] - at[0]
    # both signs of the sequence: flips up and down
    assert (jump[np.abs(jump) > 1.5 * AMP_DEG] > 0).any() and (jump[np.abs(jump) > 1.5 * AMP_DEG] < 0).any()
