"""A scripted stand-in for build/host/aeroctl-fw, for the ground-station tests: the link on a pty
(prints ``link: /dev/pts/N``), the protocol's Python twin as receiver (auth + replay), and a
small firmware-like state machine (disarmed/armed/fault, staged upload + commit refused while
armed, arm only with the active hash and a live heartbeat, heartbeat trip) with a decaying
plunge after arming. Ticks at 1 kHz in real time, telemetry every 10 ticks, status at 2 Hz.

Fault modes:
  --ack-delay S [--ack-delay-count N]  hold every ack (only the first N, if given) back S seconds
                                       (late answers: the client's timeout fires first)
  --late-first-only                    with --ack-delay: hold back only the ack of a request's
                                       first copy; a retry is answered at once (so the client
                                       takes the retry's answer: a re-executed COMMIT or ARM
                                       would show as a NACK)
  --wrong-hash                         after a commit, report another active set hash (in
                                       ack_t.active_gain_hash and status_t.gain_set_hash)
  --arm-wrong-hash                     ack ARM OK but name another active set in that ack
  --rig-hash HEX                       report this rig-model hash in status_t (default: the
                                       rig-model hash of gains/models/nata-1997.toml, as the
                                       host build); a COMMIT must name it, as on the firmware

Retries: like firmware/core/link.c, the last executed request per channel (command, gain
entry; OP_STATUS excepted) is remembered with its ack; a request with the same seq and op is
answered with that ack again, not executed. Effects are printed, one line each
(``fake_fw: commit <hash16>``, ``fake_fw: armed``, ``fake_fw: disarmed``,
``fake_fw: retry seq N answered``), so tests can count them.

Usage: fake_fw.py --key-file KEY [--symlink PATH] [fault modes]
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import select
import signal
import sys
import time
import tty
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "groundstation"))

from aeroctl.modelhash import model_sha256  # noqa: E402
from aeroctl.paths import DEFAULT_MODEL  # noqa: E402
from aeroctl.link import (
    ErrorKind,
    FrameDecoder,
    down_key,
    encode_frame,
    gain_entry_digest,  # noqa: E402
    load_channels,
    load_key,
    new_message,
    pack_name,
    tagged_lcm,
)

TICK_HZ = 1000
DECIMATION = 10
HB_TIMEOUT_S = 0.5


def other_hash(h: bytes) -> bytes:
    """A set hash that is not ``h`` (what a confused firmware might report)."""
    return hashlib.sha256(b"not " + h).digest()


def say(text: str) -> None:
    print(f"fake_fw: {text}", flush=True)


class FakeFw:
    def __init__(
        self,
        key: bytes,
        ack_delay_s: float = 0.0,
        ack_delay_count: int | None = None,
        wrong_hash: bool = False,
        arm_wrong_hash: bool = False,
        late_first_only: bool = False,
    ):
        self.table = load_channels()
        self.dec = FrameDecoder(rx_direction="up", key=key, table=self.table)
        self.down_key = down_key(key)  # acks and status are tagged as the firmware tags them
        self.counter = 0  # the signing counter of the request being answered
        self.ack_cls = self.table.get("ack_t").msg_class
        self.cmd_cls = self.table.get("command_t").msg_class
        self.tick = 0
        self.rig_hash = bytes.fromhex(model_sha256(DEFAULT_MODEL.read_text()))
        self.t0 = time.monotonic()
        self.state = 0
        self.trip = 0
        self.active_hash, self.active_name, self.n_entries = bytes(32), "", 0
        self.active_intervals: list = []
        self.staged: dict = {}
        self.entry = -1
        self.airspeed = 0.0
        self.last_hb = -10.0
        self.armed_at = None
        self.out = bytearray()
        self.ack_delay_s, self.ack_delay_left = ack_delay_s, ack_delay_count
        self.held: list = []  # (due monotonic time, ack frame) of late acks
        self.wrong_hash, self.arm_wrong_hash = wrong_hash, arm_wrong_hash
        self.last: dict = {}  # request channel id -> (seq, op, ack frame): retries
        self.late_first_only = late_first_only

    def reported_hash(self) -> bytes:
        return other_hash(self.active_hash) if self.wrong_hash and self.n_entries else self.active_hash

    def queue_ack(self, frame: bytes, retry: bool = False) -> None:
        if (
            self.ack_delay_s > 0
            and (self.ack_delay_left is None or self.ack_delay_left > 0)
            and not (retry and self.late_first_only)
        ):
            if self.ack_delay_left is not None:
                self.ack_delay_left -= 1
            self.held.append((time.monotonic() + self.ack_delay_s, frame))
        else:
            self.out += frame

    def release_acks(self, now: float) -> None:
        while self.held and self.held[0][0] <= now:
            self.out += self.held.pop(0)[1]

    def send(self, type_name, msg):
        ch = self.table.get(type_name)
        if type_name in ("ack_t", "status_t"):
            msg = tagged_lcm(self.down_key, ch.id, msg)
        self.out += encode_frame(ch, msg)

    def ack(self, seq, ch, op, result, hash_override=None):
        a = new_message("ack_t")
        a.tick, a.seq, a.request_channel, a.request_op, a.result = self.tick, seq, ch, op, result
        a.active_gain_hash = hash_override if hash_override is not None else self.reported_hash()
        a.active_entry_index, a.safety_state = self.entry, self.state
        a.request_counter = self.counter
        ack_ch = self.table.get("ack_t")
        frame = encode_frame(ack_ch, tagged_lcm(self.down_key, ack_ch.id, a))
        if not (ch == self.table.get("AEROCTL_COMMAND").id and op == self.cmd_cls.OP_STATUS):
            self.last[ch] = (seq, op, frame)
        self.queue_ack(frame)

    def status(self):
        s = new_message("status_t")
        s.tick, s.uptime_us = self.tick, int((time.monotonic() - self.t0) * 1e6)
        s.fw_version = b"fake-fw".ljust(16, b"\0")
        s.protocol_version = self.table.protocol_version
        s.gain_set_hash, s.gain_set_name = self.reported_hash(), pack_name(self.active_name)
        s.gain_entry_index, s.gain_entry_count = self.entry, self.n_entries
        s.tick_rate_hz, s.safety_state, s.trip_reason = TICK_HZ, self.state, self.trip
        s.rig_model_hash = self.rig_hash
        s.rx_counter = max(self.dec.last_counter, 0)
        self.send("status_t", s)

    def pick_entry(self):
        self.entry = next((i for i, (lo, hi) in enumerate(self.active_intervals) if lo <= self.airspeed < hi), -1)

    def on_frame(self, r):
        A, C = self.ack_cls, self.cmd_cls
        m = r.message
        self.counter = r.counter or 0
        if r.channel.name == "AEROCTL_GS_HEARTBEAT":
            self.last_hb = time.monotonic()
            return
        op = 0 if r.channel.name == "AEROCTL_GAIN_ENTRY" else m.op
        last = self.last.get(r.channel.id)
        if last and last[:2] == (m.seq, op) and not (r.channel.name == "AEROCTL_COMMAND" and op == C.OP_STATUS):
            say(f"retry seq {m.seq} answered")
            return self.queue_ack(last[2], retry=True)
        if r.channel.name == "AEROCTL_GAIN_ENTRY":
            if gain_entry_digest(m) != bytes(m.digest):
                res = A.NACK_DIGEST_MISMATCH
            elif self.state == 1:
                res = A.NACK_BAD_STATE
            else:
                if m.entry_index == 0:
                    self.staged = {}
                self.staged[m.entry_index] = m
                res = A.RESULT_OK
            return self.ack(m.seq, r.channel.id, 0, res)
        op, res = m.op, A.RESULT_OK
        if op == C.OP_ARM:
            if bytes(m.expect_gain_set_hash) != self.active_hash:
                res = A.NACK_HASH_MISMATCH
            elif any(m.expect_rig_model_hash) and bytes(m.expect_rig_model_hash) != self.rig_hash:
                res = A.NACK_RIG_MISMATCH
            elif not self.n_entries:
                res = A.NACK_NO_GAINS
            elif self.state != 0 or time.monotonic() - self.last_hb > HB_TIMEOUT_S:
                res = A.NACK_BAD_STATE
            else:
                self.state, self.armed_at = 1, self.tick
                say("armed")
                if self.arm_wrong_hash:
                    return self.ack(m.seq, r.channel.id, op, res, hash_override=other_hash(self.active_hash))
        elif op == C.OP_DISARM:
            self.state, self.trip, self.armed_at = 0, 0, None
            say("disarmed")
        elif op == C.OP_SELECT_AIRSPEED:
            self.airspeed = m.airspeed_m_s
            self.pick_entry()
        elif op == C.OP_COMMIT_GAINS:
            if bytes(m.expect_rig_model_hash) != self.rig_hash:
                res = A.NACK_RIG_MISMATCH
            elif self.state == 1:
                res = A.NACK_BAD_STATE
            elif not self.staged or len(self.staged) != next(iter(self.staged.values())).entry_count:
                res = A.NACK_INCOMPLETE_SET
            else:
                e0 = self.staged[0]
                self.active_hash = bytes(e0.set_hash)
                self.active_name = bytes(e0.set_name).split(b"\0")[0].decode()
                self.n_entries = e0.entry_count
                self.active_intervals = [
                    (self.staged[i].airspeed_lo_m_s, self.staged[i].airspeed_hi_m_s) for i in range(self.n_entries)
                ]
                self.pick_entry()
                say(f"commit {self.active_hash.hex()[:16]}")
        elif op == C.OP_STATUS:
            self.status()
        elif op in (C.OP_SAVE_GAINS, C.OP_EXCITE_START, C.OP_EXCITE_STOP, C.OP_SET_DECIMATION):
            pass
        else:
            res = A.NACK_UNKNOWN_OP
        self.ack(m.seq, r.channel.id, op, res)

    def telemetry(self):
        t = new_message("telemetry_t")
        t.tick, t.time_us = self.tick, self.tick * (1_000_000 // TICK_HZ)
        h = 0.0
        if self.armed_at is not None:
            s = (self.tick - self.armed_at) / TICK_HZ
            h = 0.01 * math.exp(-s / 0.4) * math.cos(2 * math.pi * 3.0 * s)
        t.y_plunge_m, t.n_states = h, 12
        xh = [0.0] * 16
        xh[0] = h
        t.xhat = xh
        t.safety_state, t.trip_reason = self.state, self.trip
        e = self.dec.errors
        t.frames_dropped_count = sum(e.values())
        t.crc_error_count = e[ErrorKind.CRC]
        t.auth_failure_count = e[ErrorKind.AUTH] + e[ErrorKind.REPLAY]
        self.send("telemetry_t", t)

    def advance_to(self, now: float):
        target = int((now - self.t0) * TICK_HZ)
        while self.tick < target:
            self.tick += 1
            if self.tick % DECIMATION == 0:
                self.telemetry()
            if self.tick % (TICK_HZ // 2) == 0:
                self.status()
            if self.state == 1 and time.monotonic() - self.last_hb > HB_TIMEOUT_S:
                self.state, self.trip = 2, 6


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--key-file", required=True)
    ap.add_argument("--symlink", default=None)
    ap.add_argument("--ack-delay", type=float, default=0.0, metavar="S")
    ap.add_argument("--ack-delay-count", type=int, default=None, metavar="N")
    ap.add_argument("--late-first-only", action="store_true")
    ap.add_argument("--wrong-hash", action="store_true")
    ap.add_argument("--arm-wrong-hash", action="store_true")
    ap.add_argument("--rig-hash", default=None, metavar="HEX")
    args = ap.parse_args()
    if args.ack_delay < 0 or (args.ack_delay_count is not None and args.ack_delay_count < 0):
        ap.error("--ack-delay and --ack-delay-count must be >= 0")
    fw = FakeFw(
        load_key(args.key_file),
        args.ack_delay,
        args.ack_delay_count,
        args.wrong_hash,
        args.arm_wrong_hash,
        args.late_first_only,
    )
    if args.rig_hash is not None:
        fw.rig_hash = bytes.fromhex(args.rig_hash)
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    if args.symlink:
        tmp = args.symlink + ".tmp"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, args.symlink)
    print(f"link: {name}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    os.set_blocking(master, False)
    while True:
        r, w, _ = select.select([master], [master] if fw.out else [], [], 0.005)
        if r:
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                data = b""
            for rec in fw.dec.feed_bulk(data):
                fw.on_frame(rec)
        fw.advance_to(time.monotonic())
        fw.release_acks(time.monotonic())
        if len(fw.out) > 65536:  # nobody reads the pty: drop, as a UART would
            fw.out.clear()
        if fw.out:
            try:
                n = os.write(master, fw.out)
                del fw.out[:n]
            except BlockingIOError:
                pass


if __name__ == "__main__":
    sys.exit(main())
