"""The bridge does not forward a verified signed frame signed long ago (a replayed LCM log: the
firmware's replay counter is RAM-only, so after a reboot it would accept it) or far in the
future (it would lock the firmware's replay counter ahead of every tool's clock). Against the
real firmware host build: a status request signed 60 s ago and one signed 10 min ahead never
reach the firmware (no ack, its auth counter does not move, the bridge counts them), while the
same request signed now is answered."""

from __future__ import annotations

import json
import re

import pytest
from ops_harness import aeroctl, real_fw_and_bridge, run_py

pytestmark = pytest.mark.realtime


_SEND = """
import time
from aeroctl.link import Signer, load_key, load_channels, new_message, signed_body
from aeroctl.ops.client import Client, LcmEndpoint, NoAnswer
key = load_key({key!r})
now_us = time.time_ns() // 1000
ep = LcmEndpoint(None)
ch = load_channels().get("AEROCTL_COMMAND")
got = {{}}
for name, offset_us in (("old", -60_000_000), ("ahead", 600_000_000)):
    m = new_message("command_t"); m.op = type(m).OP_STATUS; m.seq = 4242 + len(got); m.utime = now_us
    ep.send_body(ch.name, signed_body(ch, m.encode(), Signer(key, start=now_us + offset_us)))
    end = time.monotonic() + 2.0
    acked = False
    while time.monotonic() < end:
        for rch, rmsg, _raw in ep.poll(0.05):
            if rch.name == "AEROCTL_ACK" and rmsg.seq == m.seq:
                acked = True
    got[name] = acked
c = Client(ep, Signer(key), timeout_s=2.0, retries=0)
c.check(c.command(type(new_message("command_t")).OP_STATUS, "status"), "status")
print("acked", got["old"], got["ahead"], "fresh ok")
"""


def test_bridge_drops_stale_and_future_signed_frames(tmp_path):
    with real_fw_and_bridge(tmp_path) as h:
        net, key, br = h["net"], h["key"], h["br"]
        r = run_py(net, _SEND.format(key=str(key)), timeout_s=60)
        assert r.returncode == 0 and "acked False False fresh ok" in r.stdout, r.stdout + r.stderr
        r = aeroctl(net, "status", "--json", key_file=key)
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["counters"]["auth_failures"] == 0
        br.wait_for(r"not forwarding AEROCTL_COMMAND: signed 6\d\.\d s ago")
        assert br.stop() == 0
        m = re.search(r"stopped: .*dropped \(stale (\d+), future (\d+)", br.text())
        assert m and m.groups() == ("1", "1"), br.text()[-600:]
