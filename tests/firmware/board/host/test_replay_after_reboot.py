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
from aeroctl.link import FrameDecoder, Signer, encode_frame, generate_key_file, load_channels, make_command
from aeroctl.link.lcmgen import import_msgs
from aeroctl.paths import BUILD_DIR, REPO_ROOT
from aeroctl.rigcodegen import write_rig_files

pytestmark = pytest.mark.realtime


MODEL = REPO_ROOT / "gains" / "models" / "nata-1997.toml"
FW = BUILD_DIR / "host" / "aeroctl-fw"
PERSIST_STEP = 5_000_000  # REPLAY_STORE_STEP_DEFAULT: counter units (us of the tools' clock)
REPLAY_RE = re.compile(
    r"replay store (boot|exit): floor (\d+), (\d+) valid / (\d+) skipped records at boot, (\d+) writes"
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
                    return {"floor": int(m[2]), "valid": int(m[3]), "skipped": int(m[4]), "writes": int(m[5])}
            r, _, _ = select.select([self.proc.stderr], [], [], 0.2)
            if r:
                chunk = os.read(self.proc.stderr.fileno(), 4096)
                if not chunk:
                    break
                self.err += chunk
        raise AssertionError(f"no 'replay store {when}' line; stderr: {self.err.decode(errors='replace')!r}")

    def write(self, wire: bytes):
        os.write(self.fd, wire)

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
    recorded, _ = _record_command(fw, signer, table, seq=5002)
    assert fw.stop()["writes"] == 1  # persisted, but to RAM: gone with the process
    fw = start(None)
    assert fw.boot["floor"] == 0
    fw.write(recorded)
    got = fw.collect(5.0, until=lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == 5002)
    acks = _acks(got, 5002)
    assert acks and acks[0].result == M.ack_t.RESULT_OK, "the replay was refused without a stored floor?"
    fw.stop()
