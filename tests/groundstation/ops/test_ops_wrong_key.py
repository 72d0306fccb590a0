"""A bridge started with another key than the rig's: it says so once, loudly, with counts, and
the tools (signed with the right key) are refused because the firmware refuses the bridge's
heartbeats: none of them echoes its boot id with a valid tag, so it has no time and takes no
request (NACK_NO_TIME, whose one line names the bridge's key), instead of reporting an arm
that trips half a second later. `aeroctl status` shows the periodic status and says why. With
the right key the same verbs arm."""

from __future__ import annotations

import json

import pytest

from ops_harness import HOST_RIG_ARGS, REPO, Net, Proc, PY, aeroctl, make_key, start_real_fw

pytestmark = pytest.mark.realtime

SET = REPO / "gains" / "sets" / "u19p06-h20.toml"


def test_wrong_bridge_key_is_reported_once_and_arm_fails_on_refused_heartbeats(tmp_path):
    net = Net()
    rig_key = make_key(tmp_path / "rig.key")
    other = make_key(tmp_path / "other.key")
    procs = []
    try:
        fw, pty = start_real_fw(net, rig_key, tmp_path / "fw.log", HOST_RIG_ARGS)
        procs.append(fw)
        br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", pty], tmp_path / "bridge.log", key_file=other)
        procs.append(br)
        br.wait_for("connected to")
        # the firmware refuses the bridge's heartbeats, so none gives it its time: it takes no
        # request, and says so in an authenticated answer that names the bridge's key
        r = aeroctl(net, "airspeed", "16", key_file=rig_key)
        assert r.returncode == 3, (r.stdout, r.stderr)
        assert "no time yet this boot" in r.stderr and "bridge running with the rig key" in r.stderr, r.stderr
        br.wait_for("the firmware refuses signed frames: its auth-failure count rose", 20)
        r = aeroctl(net, "arm", "--gains", SET, key_file=rig_key)
        assert r.returncode == 3, (r.stdout, r.stderr)
        assert "Traceback" not in r.stderr, r.stderr
        r = aeroctl(net, "status", "--json", key_file=rig_key)
        assert r.returncode == 0 and "no time yet this boot" in r.stderr, (r.stdout, r.stderr)
        assert json.loads(r.stdout)["state"] == "disarmed"
        # the tools' frames the bridge cannot verify with its key are named too, once
        br.wait_for("signature this bridge's key does not verify", 10)
        # with the rig's key the heartbeats are accepted again and reset clears the trip
        br.stop()
        procs.remove(br)
        text = br.text()
        assert text.count("the firmware refuses signed frames") == 1, text
        assert text.count("does not verify") == 1, text
        assert "firmware auth failures" in text and "unverified" in text
        br2 = Proc(
            net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", pty], tmp_path / "bridge2.log", key_file=rig_key
        )
        procs.append(br2)
        br2.wait_for("connected to")
        for verb in (["upload", "--gains", SET], ["airspeed", "16"]):
            r = aeroctl(net, *verb, key_file=rig_key)
            assert r.returncode == 0, r.stderr
        r = aeroctl(net, "arm", "--gains", SET, "--json", key_file=rig_key)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["state"] == "armed"
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()
