"""The bridge's heartbeat must never overtake a forwarded command on the link: the firmware
keeps one replay counter for every signed channel, so a heartbeat signed after a command but
written before it makes the firmware refuse the command as a replay (the verb then only gets
through on a retry). 60 status requests back to back through the bridge to the real firmware
host build, no retries allowed: every one answered, and the firmware counts no auth failure.
"""

from __future__ import annotations

import json

import pytest
from ops_harness import aeroctl, real_fw_and_bridge, run_py

pytestmark = pytest.mark.realtime


_REQUESTS = """
from aeroctl.link import Signer, load_key
from aeroctl.ops.client import Client, LcmEndpoint
c = Client(LcmEndpoint(None), Signer(load_key({key!r})), timeout_s=2.0, retries=0)
T = type(__import__("aeroctl.link", fromlist=["new_message"]).new_message("command_t"))
for i in range(60):
    c.check(c.command(T.OP_STATUS, "status"), "status")
c.close()
print("answered 60")
"""


def test_heartbeats_never_overtake_forwarded_commands(tmp_path):
    with real_fw_and_bridge(tmp_path) as h:
        net, key = h["net"], h["key"]
        r = run_py(net, _REQUESTS.format(key=str(key)), timeout_s=240)
        assert r.returncode == 0 and "answered 60" in r.stdout, r.stdout + r.stderr
        r = aeroctl(net, "status", "--json", key_file=key)
        assert r.returncode == 0, r.stderr
        st = json.loads(r.stdout)
        assert st["counters"]["auth_failures"] == 0, st["counters"]
        assert "status: no acknowledgement" not in r.stderr
