"""Ground-station ops against the scripted fake firmware (tests/groundstation/ops/fake_fw.py): bridge, signed
requests, refusals, forged/replayed commands on the bus, logger across a firmware restart.
The same paths against the real firmware host build are in test_ops_e2e.py."""

from __future__ import annotations

import json
import os
import stat
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ops_harness import PY, REPO, Net, Proc, aeroctl, make_key, run_py, start_fake_fw

sys.path.insert(0, str(REPO / "groundstation"))

pytestmark = pytest.mark.realtime


PAPER = REPO / "gains" / "sets" / "paper-19p06.toml"
SCHED = REPO / "gains" / "sets" / "schedule-1-37.toml"


def bridge(net, port, d: Path, key=None, name="bridge.log") -> Proc:
    b = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", str(port)], d / name, key_file=key)
    b.wait_for("connected to")
    return b


@pytest.fixture
def rig(tmp_path):
    """Fake firmware + bridge with a heartbeat key, in a private LCM network."""
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    try:
        fw, pty = start_fake_fw(net, key, tmp_path / "fw.log", symlink=tmp_path / "link")
        procs.append(fw)
        br = bridge(net, tmp_path / "link", tmp_path, key)
        procs.append(br)
        yield dict(net=net, key=key, fw=fw, br=br, d=tmp_path, procs=procs)
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()


def status(rig) -> dict:
    r = aeroctl(rig["net"], "status", "--json", key_file=rig["key"])
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_keygen_mode_and_no_overwrite(tmp_path):
    net = Net()
    try:
        out = tmp_path / "k"
        r = aeroctl(net, "keygen", "--out", out)
        assert r.returncode == 0, r.stderr
        assert stat.S_IMODE(os.stat(out).st_mode) == 0o600
        before = out.read_text()
        r = aeroctl(net, "keygen", "--out", out)
        assert r.returncode != 0 and "refusing to overwrite" in r.stderr and "Traceback" not in r.stderr
        assert out.read_text() == before
    finally:
        net.close()


def test_missing_key_is_one_line_error(tmp_path):
    net = Net()
    try:
        for verb in (["arm", "--gains", PAPER], ["disarm"], ["upload", "--gains", PAPER], ["save"]):
            r = aeroctl(net, *verb, "--timeout", "0.2", "--retries", "0")
            assert r.returncode == 2, (verb, r.stderr)
            assert "AEROCTL_KEY_FILE" in r.stderr and "Traceback" not in r.stderr
        r = aeroctl(net, "upload", "--gains", PAPER, "--key-file", tmp_path / "nope")
        assert r.returncode == 2 and "not found" in r.stderr
    finally:
        net.close()


def test_tampered_gain_file_never_leaves(tmp_path):
    """The loader refuses it before any port or bus is opened."""
    net = Net()
    try:
        key = make_key(tmp_path / "k")
        text = PAPER.read_text()
        old = "K = [-94.11385671100692"
        assert old in text
        bad = text.replace(old, "K = [-95.11385671100692", 1)
        assert bad != text
        f = tmp_path / "tampered.toml"
        f.write_text(bad)
        r = aeroctl(net, "upload", "--gains", f, "--port", tmp_path / "no-such-port", key_file=key)
        assert r.returncode == 2, r.stderr
        assert "tampered.toml" in r.stderr and "port" not in r.stderr.lower()
        assert "Traceback" not in r.stderr
    finally:
        net.close()


def test_upload_arm_refusals_and_status(rig):
    net, key = rig["net"], rig["key"]
    st = status(rig)
    assert st["state"] == "disarmed" and st["fw_version"] == "fake-fw" and "counters" in st
    r = aeroctl(net, "upload", "--gains", PAPER, key_file=key)
    assert r.returncode == 0, r.stderr
    from aeroctl.gainset import load_gainset

    paper_hash = load_gainset(PAPER).set_hash().hex()
    assert paper_hash in r.stdout
    # arming with another set's hash is refused with the typed reason
    r = aeroctl(net, "arm", "--gains", SCHED, key_file=key)
    assert r.returncode == 3 and "hash_mismatch" in r.stderr, r.stderr
    r = aeroctl(net, "arm", "--gains", PAPER, key_file=key)
    assert r.returncode == 0, r.stderr
    r = aeroctl(net, "airspeed", "16", key_file=key)
    assert r.returncode == 0, r.stderr
    # upload while armed: refused, old gains stay active
    r = aeroctl(net, "upload", "--gains", SCHED, key_file=key)
    assert r.returncode == 3 and "bad_state" in r.stderr, r.stderr
    st = status(rig)
    assert st["state"] == "armed" and st["gain_set_hash"] == paper_hash
    r = aeroctl(net, "disarm", key_file=key)
    assert r.returncode == 0, r.stderr


def _stage_without_rig_check(key: Path, gains: Path) -> str:
    return f"""
from aeroctl.gainset import load_gainset
from aeroctl.link import Signer, load_key
from aeroctl.ops.client import GAIN_ENTRY, Client, LcmEndpoint
from aeroctl.ops.common import command_t
from aeroctl.ops.upload import gain_entry_messages, set_rig_hash
c = Client(LcmEndpoint(None), Signer(load_key({str(key)!r})), timeout_s=5, retries=3)
gs = load_gainset({str(gains)!r})
for m in gain_entry_messages(gs):
    assert c.request(GAIN_ENTRY, m, "entry").result == 0
for name, rig in (("the set's rig", set_rig_hash(gs)), ("no rig", bytes(32))):
    ack = c.command(command_t().OP_COMMIT_GAINS, "commit", expect_rig_model_hash=rig)
    print(name, ack.result)
c.close()
"""


def test_upload_and_arm_refuse_a_set_designed_for_another_rig(tmp_path):
    """The firmware reports the rig-model hash it was rendered from (status_t.rig_model_hash);
    upload refuses a gain set recording another model hash before staging anything (exit 2);
    staged past that check, the firmware refuses to commit it (rig_mismatch, naming the set's
    rig or none), so it never becomes active and an ARM naming it is refused (exit 3)."""
    from aeroctl.gainset import load_gainset

    other = "ab" * 32
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    try:
        fw, _ = start_fake_fw(net, key, tmp_path / "fw.log", symlink=tmp_path / "link", extra=("--rig-hash", other))
        procs.append(fw)
        procs.append(bridge(net, tmp_path / "link", tmp_path, key))
        r = aeroctl(net, "status", "--json", key_file=key)
        assert r.returncode == 0 and json.loads(r.stdout)["rig_model_hash"] == other, r.stderr
        want = load_gainset(PAPER).meta["model_sha256"]
        r = aeroctl(net, "upload", "--gains", PAPER, key_file=key)
        assert r.returncode == 2, r.stderr
        assert "designed for rig model" in r.stderr and want[:16] in r.stderr and other[:16] in r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert "fake_fw: commit" not in fw.text()
        assert json.loads(aeroctl(net, "status", "--json", key_file=key).stdout)["gain_set_hash"] == "00" * 32
        # a set staged past the ground station's check (the library, not the verb): the
        # firmware itself refuses to commit it for this rig
        r = run_py(net, _stage_without_rig_check(key, PAPER))
        assert r.returncode == 0, r.stderr
        from aeroctl.link import new_message

        rig_mismatch = type(new_message("ack_t")).NACK_RIG_MISMATCH
        assert r.stdout.split("\n")[:2] == [f"the set's rig {rig_mismatch}", f"no rig {rig_mismatch}"], r.stdout
        assert "fake_fw: commit" not in fw.text()
        assert json.loads(aeroctl(net, "status", "--json", key_file=key).stdout)["gain_set_hash"] == "00" * 32
        r = aeroctl(net, "arm", "--gains", PAPER, key_file=key)
        assert r.returncode == 3, r.stderr
        assert "fake_fw: armed" not in fw.text()
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()


def _publish_code(key_hex: str, counter: int | None, copies: int, op_name="OP_DISARM") -> str:
    return f"""
import sys, time
from aeroctl.link import Signer, load_channels, new_message, signed_body
from aeroctl.ops.bus import open_lcm
t = load_channels(); ch = t.get("AEROCTL_COMMAND")
m = new_message("command_t"); m.op = type(m).{op_name}; m.seq = 4242; m.utime = 1
body = signed_body(ch, m.encode(), Signer(bytes.fromhex("{key_hex}")), counter={counter!r})
lc = open_lcm(None)
for _ in range({copies}):
    lc.publish(ch.name, body); time.sleep(0.3)
"""


def _auth_failures(rig) -> int:
    return status(rig)["counters"]["auth_failures"]


def test_forged_and_replayed_commands_on_the_bus_are_counted(rig):
    net = rig["net"]
    before = _auth_failures(rig)
    wrong = os.urandom(32).hex()
    r = run_py(net, _publish_code(wrong, None, 2))
    assert r.returncode == 0, r.stderr
    time.sleep(0.5)
    mid = _auth_failures(rig)
    assert mid >= before + 2
    # a valid frame sent twice: the copy is a replay
    from aeroctl.link import load_key

    right = load_key(rig["key"]).hex()
    r = run_py(net, _publish_code(right, None, 3))  # one body, signed once: 2 replays
    assert r.returncode == 0, r.stderr
    time.sleep(0.5)
    assert _auth_failures(rig) >= mid + 2


def test_logger_and_bridge_survive_firmware_restart(rig):
    net, d = rig["net"], rig["d"]
    run = d / "run"
    lg = Proc(net, [PY, "-m", "aeroctl.ops.cli", "log", "--out", run], d / "log.log")
    rig["procs"].append(lg)
    lg.wait_for(r"log: +\d")  # first progress line: recording
    (d / "link").unlink()  # as a USB device node disappears (a pty number is recycled)
    rig["fw"].stop()  # firmware killed mid-log
    time.sleep(1.0)
    fw2, _ = start_fake_fw(net, rig["key"], d / "fw2.log", symlink=d / "link")
    rig["procs"].append(fw2)
    rig["br"].wait_for("reconnected to", 20)
    time.sleep(1.5)
    assert lg.stop(timeout_s=120) == 0, lg.text()
    s = json.loads((run / "summary.json").read_text())
    assert s["telemetry"]["restarts"] == 1 and s["telemetry"]["frames"] > 50
    from aeroctl.ops.runlog import load_recorded_run

    rrd = load_recorded_run(run, "rrd")
    lcm = load_recorded_run(run, "lcm")
    assert len(rrd) == len(lcm) == s["telemetry"]["frames"]
    assert np.array_equal(np.sort(rrd["tick"]), np.sort(lcm["tick"]))
    r = aeroctl(net, "plot", run)
    assert r.returncode == 0, r.stderr
    assert (run / "response.png").stat().st_size > 10_000


def test_tick_gaps():
    from aeroctl.ops.logger import tick_gaps

    assert tick_gaps(range(0, 1000, 10)) == {
        "frames": 100,
        "decimation_ticks": 10,
        "gaps": 0,
        "missing_frames": 0,
        "irregular_steps": 0,
        "restarts": 0,
    }
    t = [*range(0, 500, 10), *range(530, 1000, 10), *range(5, 100, 10)]
    g = tick_gaps(t)
    assert g["gaps"] == 1 and g["missing_frames"] == 3 and g["restarts"] == 1


def test_bulk_decoder_agrees_with_bytewise():
    import random

    from aeroctl.link import FrameDecoder, encode_frame, load_channels, new_message

    t = load_channels()
    ch = t.get("AEROCTL_TELEMETRY")
    rng = random.Random(7)
    stream = bytearray()
    for i in range(200):
        m = new_message("telemetry_t")
        m.tick = i
        f = bytearray(encode_frame(ch, m))
        if i % 7 == 3:
            f[rng.randrange(len(f) - 1)] ^= 1 << rng.randrange(8)
        stream += f
    a, b = FrameDecoder(table=t), FrameDecoder(table=t)
    ra = a.feed(bytes(stream))
    rb = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 300)
        rb += b.feed_bulk(bytes(stream[pos : pos + n]))
        pos += n
    assert [r.message.tick for r in ra] == [r.message.tick for r in rb]
    assert a.errors == b.errors and sum(a.errors.values()) > 0
