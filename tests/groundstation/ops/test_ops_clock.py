"""A tool whose clock is 50 s fast, through the bridge to the host firmware: its request is
refused with an authenticated NACK_CLOCK_AHEAD whose one line names the clock (not the key),
nothing is executed, and the correctly clocked tools go on being served, DISARM included.
With one replay counter for every tool, its request was accepted and every correct tool was
refused as a replay for 50 s (exit 4, the hint blaming the key)."""

from __future__ import annotations

import pytest

from ops_harness import aeroctl, real_fw_and_bridge, run_py

pytestmark = pytest.mark.realtime

# `aeroctl <verb>` in a process whose signing clock is `ahead` seconds fast (the tools sign with
# the wall clock in microseconds: aeroctl.link.auth.Signer)
FAST_TOOL = """
import os, sys, time
os.environ.update({env!r})
import aeroctl.link.auth as auth
from aeroctl.ops import cli

class Fast:
    def __getattr__(self, name):
        return getattr(time, name)
    def time_ns(self):
        return time.time_ns() + int({ahead} * 1e9)

auth.time = Fast()
sys.exit(cli.main({argv!r}))
"""


def _fast(net, key, ahead, *argv, sender=None):
    env = {"AEROCTL_KEY_FILE": str(key)}
    if sender is not None:
        env["AEROCTL_SENDER_ID"] = str(sender)
    return run_py(net, FAST_TOOL.format(ahead=ahead, env=env, argv=list(argv)), timeout_s=60)


def test_a_tool_50_s_fast_is_refused_naming_its_clock_and_locks_no_one_out(tmp_path):
    with real_fw_and_bridge(tmp_path) as h:
        net, key = h["net"], h["key"]
        r = aeroctl(net, "disarm", key_file=key)
        assert r.returncode == 0, r.stderr
        r = _fast(net, key, 50, "disarm")
        assert r.returncode == 3, (r.stdout, r.stderr)
        line = r.stderr.strip().splitlines()[-1]
        assert "clock is 5" in line and "s ahead of the rig's time" in line and "the key is fine" in line, line
        assert "Traceback" not in r.stderr
        # the correct tools right after it: served (DISARM too), no replay refusal
        for verb in (["disarm"], ["status", "--json"], ["disarm"]):
            r = aeroctl(net, *verb, key_file=key)
            assert r.returncode == 0, (verb, r.stdout, r.stderr)
        # a tool with a clock of its own, 3 s fast (within the firmware's 5 s), under a sender
        # id of its own: served, and the tools of this PC right after it are served at once
        # (its window is its own: no replay refusal, no retry)
        r = _fast(net, key, 3, "disarm", sender=2)
        assert r.returncode == 0, r.stderr
        r = aeroctl(net, "disarm", key_file=key)
        assert r.returncode == 0 and "retry" not in r.stderr, (r.stdout, r.stderr)
