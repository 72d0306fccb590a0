"""Ground-station verbs against a firmware that answers late.

The client (aeroctl.ops.client) waits ``--timeout`` per try and retries with a fresh counter and
the same seq; the firmware answers a retry of the request it executed last with the ack it
remembered (firmware/core/link.h "Retries"; mirrored in tests/groundstation/ops/fake_fw.py). So an ack later
than the timeout but within the whole retry budget still succeeds with exactly one effect,
and one later than the budget fails with one error line (exit 4). Stale acks (of earlier
tries or requests) are ignored.

Three levels: the client alone against a scripted endpoint; the verbs through the bridge to
fake_fw.py --ack-delay; the verbs through the bridge and tests/groundstation/ops/pty_proxy.py (firmware ->
ground bytes held back) to the real firmware host build.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ops_harness import PY, REPO, Net, Proc, aeroctl, fake_fw_and_bridge, make_key, require_fw, start_real_fw  # noqa: E402

pytestmark = pytest.mark.realtime


PAPER = REPO / "gains" / "sets" / "paper-19p06.toml"
HOLDS = REPO / "gains" / "sets" / "u19p06-h20.toml"
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
RIG = REPO / "build" / "gen" / "rig_config.txt"
PROXY = Path(__file__).with_name("pty_proxy.py")
# per-try timeout and retries the late tests pass: a budget of 4 x 0.5 = 2 s per request
FAST = ["--timeout", "0.5", "--retries", "3"]
# the real firmware behind the proxy: a request is answered 1.5 s after its first try (retry at
# 0.5 s + 1 s delay); a 3 s budget leaves room for a loaded machine
SLOW_LINK = ["--timeout", "0.5", "--retries", "5"]


# -- the client alone ---------------------------------------------------------------------------
class ScriptedEndpoint:
    """Plays the firmware for Client: ``answer(sends, seq)`` returns what the next poll gets."""

    via = "scripted endpoint"

    def __init__(self, answer):
        from aeroctl.link import down_key, load_channels

        self.table = load_channels()
        self.answer = answer
        self.sends = 0
        self.seq = None
        self.first_counter = {}  # seq -> signing counter of its first try (what the firmware echoes)
        self.dk = down_key(bytes(range(32)))

    def send_body(self, channel_name, body):
        from aeroctl.link import body_counter

        self.sends += 1
        self.first_counter.setdefault(self.seq, body_counter(self.table.get(channel_name), body))

    def poll(self, timeout_s):
        import time

        from aeroctl.link import tagged_lcm

        time.sleep(min(timeout_s, 0.005))
        out = []
        for c, m in self.answer(self.sends, self.seq):
            ch = self.table.by_name[c]
            if not m.request_counter:  # answers to this tool's requests, tagged like the firmware's
                m.request_counter = self.first_counter.get(m.seq, 0)
            raw = tagged_lcm(self.dk, ch.id, m)
            out.append((ch, m, raw))
        return out

    def close(self):
        pass


def _ack(seq, channel="AEROCTL_COMMAND", op=None, result=0, tick=0):
    from aeroctl.link import load_channels, new_message

    a = new_message("ack_t")
    a.seq, a.request_channel, a.result, a.tick = seq, load_channels().get(channel).id, result, tick
    a.request_op = type(new_message("command_t")).OP_ARM if op is None else op
    return ("AEROCTL_ACK", a)


def _client(answer, retries=3, timeout_s=0.2):
    from aeroctl.link import Signer
    from aeroctl.ops.client import Client

    ep = ScriptedEndpoint(answer)
    log = []
    c = Client(ep, Signer(bytes(range(32))), timeout_s=timeout_s, retries=retries, log=log.append)
    orig = c.next_seq

    def next_seq():
        ep.seq = orig()
        return ep.seq

    c.next_seq = next_seq
    return c, ep, log


def _arm(c):
    from aeroctl.link import new_message

    cmd = type(new_message("command_t"))
    return c.command(cmd.OP_ARM, "arm", expect_gain_set_hash=bytes(32))


def test_client_ignores_stale_and_foreign_acks():
    from aeroctl.link import new_message

    cmd = type(new_message("command_t"))

    def answer(sends, seq):
        return [
            _ack(seq - 1, tick=1),  # an earlier request's
            _ack(seq, channel="AEROCTL_GAIN_ENTRY", op=0, tick=2),  # another channel
            _ack(seq, op=cmd.OP_DISARM, tick=3),  # another op
            _ack(seq, tick=42),
        ]

    c, ep, log = _client(answer)
    assert _arm(c).tick == 42
    assert ep.sends == 1 and log == []


def test_client_takes_the_late_ack_of_its_first_try_during_a_retry():
    # nothing until the second try was sent, then only acks of older seqs and the right one
    def answer(sends, seq):
        return [_ack(seq - 3), _ack(seq, tick=7)] if sends >= 2 else [_ack(seq - 1)]

    c, ep, log = _client(answer)
    assert _arm(c).tick == 7
    assert ep.sends == 2 and len(log) == 1 and "retry 1/3" in log[0]


def test_client_gives_up_with_one_error_when_only_stale_acks_come():
    from aeroctl.ops.client import NoAnswer

    c, ep, log = _client(lambda sends, seq: [_ack(seq - 1)], retries=2, timeout_s=0.1)
    with pytest.raises(NoAnswer) as e:
        _arm(c)
    assert e.value.exit_code == 4 and ep.sends == 3 and len(log) == 2
    assert "\n" not in str(e.value) and "may have executed" in str(e.value)


# -- through the bridge to the fake firmware ------------------------------------------------------
@pytest.fixture
def late_fake(tmp_path, request):
    """fake_fw.py with the marker's extra arguments + bridge, in a private LCM network."""
    with fake_fw_and_bridge(tmp_path, request.param) as rig:
        yield rig


def _one_error_line(r) -> str:
    err = r.stderr.strip()
    assert "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and err.splitlines()[-1] == errors[0], err
    return errors[0]


# every ack 1.2 s late (the first try's ack wins, the retries' acks come stale), or only the
# first copy's (the retry's remembered ack wins: the case a re-executed retry would NACK)
@pytest.mark.parametrize(
    "late_fake",
    [["--ack-delay", "1.2"], ["--ack-delay", "1.2", "--late-first-only"]],
    indirect=True,
    ids=["all-late", "first-late"],
)
def test_upload_and_arm_succeed_once_when_acks_are_later_than_the_timeout(late_fake):
    from aeroctl.gainset import load_gainset

    net, key, fw = late_fake["net"], late_fake["key"], late_fake["fw"]
    want = load_gainset(PAPER).set_hash().hex()
    r = aeroctl(net, "upload", "--gains", PAPER, *FAST, key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    assert "retry 1/3" in r.stderr and want in r.stdout
    r = aeroctl(net, "arm", "--gains", PAPER, *FAST, key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    assert "retry 1/3" in r.stderr and "state armed" in r.stdout
    log = fw.text()
    # exactly one effect each; the retries were answered from the remembered ack
    assert re.findall(r"fake_fw: commit (\w+)", log) == [want[:16]], log
    assert log.count("fake_fw: armed") == 1, log
    assert "fake_fw: retry seq" in log, log
    r = aeroctl(net, "status", "--json", key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    st = json.loads(r.stdout)
    assert st["gain_set_hash"] == want and st["state"] == "armed", st


@pytest.mark.parametrize("late_fake", [["--ack-delay", "3.0"]], indirect=True)
def test_upload_and_arm_fail_with_one_line_when_acks_are_later_than_the_budget(late_fake):
    net, key = late_fake["net"], late_fake["key"]
    for verb in (["upload", "--gains", PAPER], ["arm", "--gains", PAPER]):
        r = aeroctl(net, *verb, *FAST, key_file=key, timeout_s=60)
        assert r.returncode == 4, (verb, r.stderr)
        line = _one_error_line(r)
        assert "no acknowledgement after 4 tries" in line and "may have executed" in line, line
    assert late_fake["br"].p.poll() is None, "the bridge died"


# -- through the bridge and a delaying proxy to the real firmware ---------------------------------
def test_real_firmware_behind_a_slow_link_uploads_and_arms_once(tmp_path):
    require_fw()
    assert RIG.exists(), f"{RIG.relative_to(REPO)} missing (make rig-header)"
    from aeroctl.gainset import load_gainset

    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    try:
        fw, pty = start_real_fw(
            net, key, tmp_path / "fw.log", ["--model", MODEL, "--rig", RIG, "--speed", "16", "--release-at", "0.5"]
        )
        procs.append(fw)
        # every firmware byte 1 s late and the first ack of each request lost: each request
        # is answered only through its retry
        px = Proc(
            net,
            [PY, PROXY, "--fw-pty", pty, "--symlink", tmp_path / "tty", "--delay", "1.0", "--lose-first-ack"],
            tmp_path / "proxy.log",
        )
        procs.append(px)
        px.wait_for("link: ")
        br = Proc(
            net,
            [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", tmp_path / "tty"],
            tmp_path / "bridge.log",
            key_file=key,
        )
        procs.append(br)
        br.wait_for("connected to")
        want = load_gainset(HOLDS).set_hash().hex()
        r = aeroctl(net, "upload", "--gains", HOLDS, *SLOW_LINK, key_file=key, timeout_s=60)
        # without the firmware's retry answer the retried COMMIT is refused: incomplete_set
        assert r.returncode == 0, r.stderr
        assert "retry 1/5" in r.stderr and want in r.stdout
        r = aeroctl(net, "airspeed", "16", *SLOW_LINK, key_file=key, timeout_s=60)
        assert r.returncode == 0, r.stderr
        r = aeroctl(net, "arm", "--gains", HOLDS, *SLOW_LINK, key_file=key, timeout_s=60)
        # without it the retried ARM is refused: bad_state (already armed)
        assert r.returncode == 0, r.stderr
        assert "retry 1/5" in r.stderr and "state armed" in r.stdout
        r = aeroctl(net, "status", "--json", *SLOW_LINK, key_file=key, timeout_s=60)
        assert r.returncode == 0, r.stderr
        st = json.loads(r.stdout)
        # armed once and still armed (the host build's real-time pacing never reports
        # overruns: RELIABILITY F9)
        assert st["gain_set_hash"] == want, json.dumps(st)
        assert st["state"] == "armed", json.dumps(st)
        px.stop()
        assert re.search(r"acks lost [1-9]", px.text()), px.text()
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()
