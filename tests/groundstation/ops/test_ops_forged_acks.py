"""Authenticated downlink. A process without the key answers every command
it sees on the bus with a forged ack (same seq, channel and op, OK, disarmed) and every status
request with a forged status. Before, the tools took the first ack echoing seq/channel/op:
``aeroctl disarm`` exited 0 "disarmed" while the firmware, which never got the DISARM, was
still armed. Now an ack counts only with the firmware's tag and the counter of a request the
tool signed, a status only with the tag and sent after the request: the forged ones are
ignored, counted and named once, and no verb reports success from them.

The real host firmware is armed through a bridge on the test's bus; the tools then talk on a
second bus where only the forger listens (the DISARM never reaches the firmware, as when a
lagging bridge dropped it), then on the firmware's bus with the forger answering there too.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from ops_harness import HOST_RIG_ARGS, PY, REPO, Net, Proc, aeroctl, make_key, require_fw, start_bridge, start_real_fw

pytestmark = pytest.mark.realtime

FORGER = Path(__file__).with_name("forger.py")
SET = REPO / "gains" / "sets" / "schedule-1-37.toml"


def _status(net, key, url=None) -> dict:
    args = ["status", "--json"] + (["--lcm-url", url] if url else [])
    r = aeroctl(net, *args, key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_forged_acks_and_status_are_ignored_counted_and_never_reported_as_success(tmp_path):
    require_fw()
    net = Net()
    key = make_key(tmp_path / "rig.key")
    other_bus = net.url.replace(f":{net.port}?", f":{net.port + 1}?")
    procs = []
    try:
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", [*HOST_RIG_ARGS, "--speed", "16"])
        procs.append(fw)
        procs.append(start_bridge(net, pty, key, tmp_path / "bridge.log"))
        for verb in (["upload", "--gains", SET], ["airspeed", "16"], ["arm", "--gains", SET]):
            r = aeroctl(net, *verb, key_file=key, timeout_s=120)
            assert r.returncode == 0, (verb, r.stderr)
        assert _status(net, key)["state"] == "armed"

        # a bus where only the forger answers: nothing reaches the firmware
        forger = Proc(net, [PY, FORGER, "--lcm-url", other_bus], tmp_path / "forger.log")
        procs.append(forger)
        forger.wait_for("forger: ready")
        t = ("--timeout", "0.5", "--retries", "1", "--lcm-url", other_bus)
        r = aeroctl(net, "disarm", *t, key_file=key, timeout_s=60)
        assert r.returncode == 4, f"a forged ack was taken for the firmware's: {r.returncode} {r.stdout} {r.stderr}"
        assert "disarmed" not in r.stdout
        assert r.stderr.count("does not carry the firmware's tag") == 1, r.stderr  # named once
        assert "2 ack(s)" in r.stderr, r.stderr  # both tries' forged acks counted
        r = aeroctl(net, "status", "--json", *t, key_file=key, timeout_s=60)
        assert r.returncode == 4 and not r.stdout, (r.returncode, r.stdout, r.stderr)
        r = aeroctl(net, "arm", "--gains", SET, *t, key_file=key, timeout_s=60)
        assert r.returncode == 4, (r.returncode, r.stdout, r.stderr)
        r = aeroctl(net, "upload", "--gains", SET, *t, key_file=key, timeout_s=60)
        assert r.returncode == 4, (r.returncode, r.stdout, r.stderr)
        # without the key nothing can be checked: the status is shown, marked unverified
        r = aeroctl(net, "status", "--json", "--lcm-url", other_bus, "--timeout", "0.5", timeout_s=60)
        assert r.returncode == 0 and json.loads(r.stdout)["verified"] is False, (r.stdout, r.stderr)
        assert "unverified" in r.stderr
        forger.stop()
        assert "forger: forged" in forger.text()
        st = _status(net, key)
        assert st["state"] == "armed" and st["verified"] is True, st  # the truth: still armed

        # the forger on the firmware's own bus, answering first: the real acks still count
        forger = Proc(net, [PY, FORGER, "--lcm-url", net.url], tmp_path / "forger2.log")
        procs.append(forger)
        forger.wait_for("forger: ready")
        st = _status(net, key)
        assert st["state"] == "armed" and st["fw_version"] != "forged" and st["ignored"]["status"] >= 1, st
        r = aeroctl(net, "disarm", key_file=key, timeout_s=60)
        assert r.returncode == 0 and "disarmed" in r.stdout, (r.returncode, r.stdout, r.stderr)
        assert "does not carry the firmware's tag" in r.stderr
        time.sleep(0.1)
        assert _status(net, key)["state"] == "disarmed"
    finally:
        for p in procs:
            p.stop()
        net.close()
