"""A signed frame recorded before a firmware restart and written straight onto the serial line
after it: refused when the replay floor is persisted (host build with --flash, the replay
region of firmware/core/replay_store.h), accepted when it is not (no --flash: RAM only, the old
behaviour on every board). Also shows the documented residual window: a frame accepted after
the last persisted floor (less than persist_step = 5 s of signing counter before the stop) is
accepted once more after the restart, and only once.
"""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import time
import tty
from pathlib import Path

import pytest
from aeroctl.link import (
    FrameDecoder,
    Signer,
    down_key,
    encode_frame,
    generate_key_file,
    load_channels,
    make_command,
    new_message,
    tag_ok,
)
from aeroctl.link.lcmgen import import_msgs
from aeroctl.paths import BUILD_DIR, REPO_ROOT
from aeroctl.rigcodegen import write_rig_files

pytestmark = pytest.mark.realtime


MODEL = REPO_ROOT / "gains" / "models" / "nata-1997.toml"
FW = BUILD_DIR / "host" / "aeroctl-fw"
PERSIST_STEP = 5_000_000  # REPLAY_STORE_STEP_DEFAULT: counter units (us of the tools' clock)
REPLAY_RE = re.compile(
    r"replay store (boot|exit): floor (\d+), (\d+) valid / (\d+) skipped records at boot, (\d+) writes"
    r".*; bridge floor (\d+), boot (\d+)"
)


class Fw:
    """aeroctl-fw on a pty, real-time paced; stderr is read line by line for the replay-store lines."""

    def __init__(self, tmp: Path, flash: Path | None):
        write_rig_files(MODEL, tmp)
        args = [
            str(FW),
            "--model",
            str(MODEL),
            "--rig",
            str(tmp / "rig_config.txt"),
            "--key-file",
            str(tmp / "rig.key"),
            "--realtime",
            "--duration",
            "120",
        ]
        if flash is not None:
            args += ["--flash", str(flash)]
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = self.proc.stdout.readline().decode()
        assert line.startswith("link: "), (
            line,
            self.proc.stderr.read().decode() if self.proc.poll() is not None else "",
        )
        self.fd = os.open(line.split(": ", 1)[1].strip(), os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)
        self.dec = FrameDecoder(rx_direction="down")
        self.err = b""
        self.boot = self.replay_line("boot")

    def replay_line(self, when: str, timeout: float = 20.0) -> dict:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.err.decode(errors="replace").splitlines():
                m = REPLAY_RE.search(line)
                if m and m[1] == when:
                    return {
                        "floor": int(m[2]),
                        "valid": int(m[3]),
                        "skipped": int(m[4]),
                        "writes": int(m[5]),
                        "bridge_floor": int(m[6]),
                        "boot": int(m[7]),
                    }
            r, _, _ = select.select([self.proc.stderr], [], [], 0.2)
            if r:
                chunk = os.read(self.proc.stderr.fileno(), 4096)
                if not chunk:
                    break
                self.err += chunk
        raise AssertionError(f"no 'replay store {when}' line; stderr: {self.err.decode(errors='replace')!r}")

    def write(self, wire: bytes):
        os.write(self.fd, wire)

    def boot_id(self, key: bytes) -> int:
        """The boot id of the next status whose tag is the firmware's (2 Hz)."""
        table = load_channels()
        ch = table.get("AEROCTL_STATUS")
        got = self.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_STATUS")
        st = [m for m in got if m.channel.name == "AEROCTL_STATUS"]
        assert st and tag_ok(down_key(key), ch.id, st[-1].lcm_bytes), "no authentic status"
        return st[-1].message.boot_id

    def give_time(self, key: bytes) -> int:
        """What the bridge does after a boot: a heartbeat (sender 1, the wall clock) echoing the
        boot id of an authentic status; the firmware takes its time from it. Returns the id."""
        boot = self.boot_id(key)
        hb = new_message("gs_heartbeat_t")
        hb.boot_id = boot
        self.write(encode_frame(load_channels().get("AEROCTL_GS_HEARTBEAT"), hb, Signer(key, sender=1)))
        return boot

    def collect(self, seconds: float, until=None) -> list:
        got = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            r, _, _ = select.select([self.fd], [], [], 0.1)
            if r:
                for m in self.dec.feed(os.read(self.fd, 65536)):
                    got.append(m)
                    if until and until(m):
                        return got
        return got

    def stop(self) -> dict:
        """SIGTERM (the process ends as at a power cut: nothing extra is persisted on the way out)."""
        self.proc.send_signal(signal.SIGTERM)
        info = self.replay_line("exit")
        self.proc.wait(timeout=20)
        os.close(self.fd)
        return info

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=20)
        try:
            os.close(self.fd)
        except OSError:
            pass


def _acks(msgs, seq):
    return [m.message for m in msgs if m.channel.name == "AEROCTL_ACK" and m.message.seq == seq]


def _auth_failures(msgs):
    t = [m.message.auth_failure_count for m in msgs if m.channel.name == "AEROCTL_TELEMETRY"]
    assert t, "no telemetry"
    return t[-1]


@pytest.fixture
def rig(tmp_path):
    if not FW.exists():
        pytest.fail(f"{FW} missing: run `make fw-host`")
    key = generate_key_file(tmp_path / "rig.key")
    started = []

    def start(flash):
        f = Fw(tmp_path, flash)
        started.append(f)
        return f

    yield Signer(key), start
    for f in started:
        f.kill()


def _record_command(fw, signer, table, seq):
    """Send a signed SET_DECIMATION, return (its exact wire bytes, its counter) once acked OK."""
    M = import_msgs()
    counter = signer.next_counter()
    wire = encode_frame(
        table.get("AEROCTL_COMMAND"),
        make_command(M.command_t.OP_SET_DECIMATION, seq=seq, telemetry_decimation=20),
        signer,
        counter,
    )
    fw.write(wire)
    got = fw.collect(10.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == seq)
    acks = _acks(got, seq)
    assert acks and acks[0].result == M.ack_t.RESULT_OK, acks
    return wire, counter


def _status_frame(signer, table, seq):
    M = import_msgs()
    counter = signer.next_counter()
    return encode_frame(
        table.get("AEROCTL_COMMAND"), make_command(M.command_t.OP_STATUS, seq=seq), signer, counter
    ), counter


def _is_refused(fw, wire, seq):
    """Write a recorded frame; True when it got no ack and counted one auth failure."""
    before = _auth_failures(fw.collect(1.0))
    fw.write(wire)
    got = fw.collect(1.5)
    if _acks(got, seq):
        return False
    assert _auth_failures(got) == before + 1, (before, _auth_failures(got))
    return True


def test_recorded_command_is_refused_after_restart_with_persisted_floor(rig, tmp_path):
    signer, start = rig
    table = load_channels()
    M = import_msgs()
    flash = tmp_path / "flash.bin"
    fw = start(flash)
    assert fw.boot["floor"] == 0 and fw.boot["valid"] == 0
    fw.give_time(signer.key)
    recorded, c0 = _record_command(fw, signer, table, seq=5001)
    # signed traffic for more than persist_step: a second floor record is written meanwhile
    sent = []
    t_end = time.monotonic() + 1.5 * PERSIST_STEP / 1e6
    seq = 6000
    while time.monotonic() < t_end:
        seq += 1
        wire, c = _status_frame(signer, table, seq)
        fw.write(wire)
        assert _acks(
            fw.collect(5.0, until=lambda m, s=seq: m.channel.name == "AEROCTL_ACK" and m.message.seq == s), seq
        )
        sent.append((seq, c, wire))
    info = fw.stop()
    assert info["writes"] >= 2, info  # the first accepted counter at once, then one persist_step later
    floor = info["floor"]
    assert c0 + PERSIST_STEP <= floor <= sent[-1][1], (c0, floor, sent[-1][1])
    assert flash.stat().st_size == 2 * 32768 + 4096  # gain slots A, B, then the replay region

    fw = start(flash)
    assert fw.boot["floor"] == floor and fw.boot["skipped"] == 0
    fw.give_time(signer.key)
    # the recorded command, written straight onto the line: refused as a replay
    assert _is_refused(fw, recorded, 5001)
    # a recorded status request below the floor: refused too
    old = [s for s in sent if s[1] <= floor]
    assert _is_refused(fw, old[-1][2], old[-1][0])
    # the residual window: one accepted after the last floor written is accepted once more, once
    recent = [s for s in sent if s[1] > floor]
    assert recent, "the run ended exactly on a floor write; the window check needs one frame after it"
    s_seq, _, s_wire = recent[0]
    fw.write(s_wire)
    assert _acks(fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == s_seq), s_seq)
    assert _is_refused(fw, s_wire, s_seq)
    # a freshly signed command is accepted
    fresh_wire, _ = _status_frame(signer, table, 7001)
    fw.write(fresh_wire)
    acks = _acks(fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == 7001), 7001)
    assert acks and acks[0].result == M.ack_t.RESULT_OK
    fw.stop()


def test_without_persisted_floor_a_recorded_command_is_accepted_after_restart(rig):
    """The RAM-only case (no --flash; what every board did before the replay store): the hole."""
    signer, start = rig
    table = load_channels()
    M = import_msgs()
    fw = start(None)
    fw.give_time(signer.key)
    recorded, _ = _record_command(fw, signer, table, seq=5002)
    # the boot id, the heartbeat's and the command's floors: persisted, but to RAM, gone with
    # the process
    assert fw.stop()["writes"] == 3
    fw = start(None)
    assert fw.boot["floor"] == 0
    assert fw.give_time(signer.key) == 1  # RAM: every boot is boot 1
    fw.write(recorded)
    got = fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == 5002)
    acks = _acks(got, 5002)
    assert acks and acks[0].result == M.ack_t.RESULT_OK, "the replay was refused without a stored floor?"
    fw.stop()


def _command_ack(fw, signer, table, seq, op_name="OP_STATUS"):
    """Sign and send one command now; its ack (None: no answer within 5 s)."""
    M = import_msgs()
    wire = encode_frame(
        table.get("AEROCTL_COMMAND"),
        make_command(getattr(M.command_t, op_name), seq=seq),
        signer,
        signer.next_counter(),
    )
    fw.write(wire)
    acks = _acks(fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == seq), seq)
    return acks[0] if acks else None


def test_a_replayed_frame_after_a_reboot_does_not_lock_anyone_out(rig, tmp_path):
    """Frames accepted in the last seconds before a restart (above the persisted floors) are
    written onto the line first after it, 8 s later. None of them sets the firmware's time (an
    old heartbeat names the old boot; a command before the time is refused NACK_NO_TIME, not
    executed), so the bridge's heartbeat of the new boot does and a correctly clocked tool is
    served. Anchored on the first signed frame, the replayed heartbeat put the firmware's time
    8 s in the past and every correct tool was refused as clock-ahead for the whole boot."""
    signer, start = rig
    table = load_channels()
    M = import_msgs()
    flash = tmp_path / "flash.bin"
    fw = start(flash)
    boot1 = fw.give_time(signer.key)  # persisted at once (the first of its sender)
    assert _command_ack(fw, signer, table, 100).result == M.ack_t.RESULT_OK  # persisted at once
    hb = new_message("gs_heartbeat_t")
    hb.boot_id = boot1
    old_hb = encode_frame(table.get("AEROCTL_GS_HEARTBEAT"), hb, Signer(signer.key, sender=1))
    fw.write(old_hb)  # accepted, within persist_step: not persisted
    c2 = signer.next_counter()
    old_cmd = encode_frame(
        table.get("AEROCTL_COMMAND"),
        make_command(M.command_t.OP_SET_DECIMATION, seq=101, telemetry_decimation=20),
        signer,
        c2,
    )
    fw.write(old_cmd)
    acks = _acks(fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == 101), 101)
    assert acks and acks[0].result == M.ack_t.RESULT_OK
    recorded_at = time.monotonic()
    info = fw.stop()
    assert info["floor"] < c2, info  # both in the residual window

    fw = start(flash)
    assert fw.boot["boot"] == boot1 + 1, fw.boot
    time.sleep(max(0.0, 8.0 - (time.monotonic() - recorded_at)))
    fw.write(old_hb)
    fw.write(old_cmd)
    acks = _acks(fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == 101), 101)
    assert acks and acks[0].result == M.ack_t.NACK_NO_TIME, acks
    assert fw.give_time(signer.key) == boot1 + 1
    ack = _command_ack(fw, signer, table, 200, "OP_DISARM")
    assert ack is not None and ack.result == M.ack_t.RESULT_OK, ack
    fw.stop()


def test_a_far_future_counter_is_refused_and_never_persisted(rig, tmp_path):
    """A command signed an hour ahead (a tool with a wrong clock, straight on the line as
    through --port): refused NACK_CLOCK_AHEAD with how far, never executed, and its counter never
    reaches storage, so after a restart a correctly clocked tool is served. Accepted and
    persisted, it locked every tool of its sender out across reboots for that hour."""
    signer, start = rig
    table = load_channels()
    M = import_msgs()
    flash = tmp_path / "flash.bin"
    fw = start(flash)
    fw.give_time(signer.key)
    future = Signer(signer.key, start=time.time_ns() // 1000 + 3_600_000_000)
    ack = _command_ack(fw, future, table, 300, "OP_DISARM")
    assert ack is not None and ack.result == M.ack_t.NACK_CLOCK_AHEAD, ack
    assert 3590 < ack.limit_value < 3610, ack.limit_value
    assert _command_ack(fw, signer, table, 301).result == M.ack_t.RESULT_OK
    info = fw.stop()
    assert 0 < info["floor"] < time.time_ns() // 1000 + 60_000_000, info

    fw = start(flash)
    assert fw.boot["floor"] == info["floor"]
    fw.give_time(signer.key)
    ack = _command_ack(fw, signer, table, 302, "OP_DISARM")
    assert ack is not None and ack.result == M.ack_t.RESULT_OK, ack
    fw.stop()
