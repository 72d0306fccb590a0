"""A serial "cable" for the ground-station fault tests, between the bridge and a firmware pty
(the real host build, build/host/aeroctl-fw, or fake_fw.py).

It opens the firmware's pty, makes a new pty for the bridge and points ``--symlink`` at it
(as a udev rule gives a board a stable name), then copies bytes both ways:
  ground -> firmware   at once
  firmware -> ground   held back ``--delay`` seconds (late answers; order kept); with
                       ``--lose-first-ack`` the first ack_t of every request (channel, seq,
                       op) is thrown away, so only the answer to a retry gets through (an ack
                       lost on the wire: the case where a re-executed retry would show)
Unplug and replug, as a USB serial adapter pulled and put back:
  SIGUSR1  unplug: the symlink goes, the bridge side of the pty is closed (the bridge's reads
           fail with EIO / hang-up); firmware output meanwhile is read and thrown away (the
           firmware keeps running), bytes held back are lost
  SIGUSR2  replug: a new pty, the symlink points at it again
With ``--baud B`` the ground -> firmware direction runs at most B/10 bytes a second (8N1), as a
UART at the board's rate does: bytes the bridge writes faster wait in the cable, in order (a
pty without it has no rate and hides a bridge that floods the line).
Prints ``link: PATH`` once the symlink is there, ``proxy: unplugged`` and
``proxy: replugged PTY``; on exit (SIGTERM) one ``proxy: ...`` line with byte counts.

Usage: pty_proxy.py --fw-pty /dev/pts/N --symlink PATH [--delay S] [--lose-first-ack]
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import termios
import time
import tty
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "groundstation"))


def say(text: str) -> None:
    print(text, flush=True)


class Proxy:
    def __init__(self, fw_pty: str, symlink: str, delay_s: float, lose_first_ack: bool = False, baud: int = 0):
        self.symlink, self.delay_s = symlink, delay_s
        self.up_rate = baud / 10.0  # bytes per second, 0 = no limit
        self.up_tokens, self.up_t = 0.0, time.monotonic()
        self.lose_first_ack = lose_first_ack
        self.partial = b""  # firmware bytes after the last delimiter (--lose-first-ack)
        self.acks_seen: set = set()
        if lose_first_ack:
            from aeroctl.link import FrameDecoder, load_channels

            self.table = load_channels()
            self.decoder = lambda: FrameDecoder(rx_direction="down", table=self.table)
        try:
            self.fw = os.open(fw_pty, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            sys.exit(f"pty_proxy: error: cannot open {fw_pty}: {exc.strerror}")
        tty.setraw(self.fw, termios.TCSANOW)
        self.gs = None  # master of the bridge-side pty, None while unplugged
        self.gs_slave = None
        self.held: list = []  # (due, bytes) firmware -> ground
        self.to_fw = bytearray()
        self.to_gs = bytearray()
        self.stats = {"up": 0, "down": 0, "down_discarded": 0, "plugs": 0, "acks_lost": 0}
        self.want = None  # "unplug" / "replug", set by the signal handlers
        self.stop = False

    def plug(self) -> str:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        name = os.ttyname(slave)
        # keep the slave open here too: the bridge closing and reopening it must not hang it up
        self.gs, self.gs_slave = master, slave
        tmp = self.symlink + ".tmp"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, self.symlink)
        self.stats["plugs"] += 1
        return name

    def unplug(self) -> None:
        if os.path.lexists(self.symlink):
            os.unlink(self.symlink)
        for fd in (self.gs, self.gs_slave):
            if fd is not None:
                os.close(fd)
        self.gs = self.gs_slave = None
        self.stats["down_discarded"] += sum(len(b) for _, b in self.held) + len(self.to_gs)
        self.held.clear()
        self.to_gs.clear()
        self.to_fw.clear()

    def step(self) -> None:
        rd = [self.fw] + ([self.gs] if self.gs is not None else [])
        if self.up_rate:  # refill; wait for the line instead of spinning on a writable pty
            t = time.monotonic()
            self.up_tokens = min(self.up_rate * 0.01, self.up_tokens + (t - self.up_t) * self.up_rate)
            self.up_t = t
        fw_ready = self.to_fw and (not self.up_rate or self.up_tokens >= 1.0)
        wr = ([self.fw] if fw_ready else []) + ([self.gs] if self.gs is not None and self.to_gs else [])
        try:
            r, w, _ = select.select(rd, wr, [], 0.005)
        except InterruptedError:
            return
        now = time.monotonic()
        if self.fw in r:
            data = self._read(self.fw)
            if data is None:
                self.stop = True  # the firmware went away
                return
            if self.gs is None:
                self.stats["down_discarded"] += len(data)
            elif data:
                data = self.filter_acks(data) if self.lose_first_ack else data
                if data:
                    self.held.append((now + self.delay_s, data))
        if self.gs is not None and self.gs in r:
            data = self._read(self.gs)
            if data:
                self.to_fw += data
                self.stats["up"] += len(data)
        while self.held and self.held[0][0] <= now:
            self.to_gs += self.held.pop(0)[1]
        if self.fw in w and self.to_fw:
            budget = min(len(self.to_fw), int(self.up_tokens)) if self.up_rate else len(self.to_fw)
            n = self._write(self.fw, self.to_fw[:budget]) if budget else 0
            self.up_tokens -= n
            del self.to_fw[:n]
        if self.gs is not None and self.to_gs:
            n = self._write(self.gs, self.to_gs)
            self.stats["down"] += n
            del self.to_gs[:n]
            if len(self.to_gs) > 65536:  # nobody reads: drop, as a UART would
                self.stats["down_discarded"] += len(self.to_gs)
                self.to_gs.clear()

    def filter_acks(self, data: bytes) -> bytes:
        """Whole frames of ``data`` (the rest waits for its delimiter), minus first acks."""
        frames = (self.partial + data).split(b"\0")
        self.partial = frames.pop()
        out = bytearray()
        for f in frames:
            if not f:
                out += b"\0"
                continue
            recs = self.decoder().feed_bulk(f + b"\0")
            if recs and recs[0].channel.name == "AEROCTL_ACK":
                a = recs[0].message
                k = (a.request_channel, a.seq, a.request_op)
                if k not in self.acks_seen:
                    self.acks_seen.add(k)
                    self.stats["acks_lost"] += 1
                    continue
            out += f + b"\0"
        return bytes(out)

    @staticmethod
    def _read(fd):
        try:
            return os.read(fd, 65536)
        except BlockingIOError:
            return b""
        except OSError:
            return None

    @staticmethod
    def _write(fd, buf) -> int:
        try:
            return os.write(fd, buf)
        except (BlockingIOError, OSError):
            return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fw-pty", required=True, help="the firmware's pty (its 'link:' line)")
    ap.add_argument("--symlink", required=True, help="stable path the bridge opens")
    ap.add_argument(
        "--delay", type=float, default=0.0, metavar="S", help="hold firmware -> ground bytes back S seconds (default 0)"
    )
    ap.add_argument(
        "--baud",
        type=int,
        default=0,
        metavar="B",
        help="ground -> firmware at most B/10 bytes per second (default: no limit)",
    )
    ap.add_argument(
        "--lose-first-ack",
        action="store_true",
        help="drop the first ack_t of every request (only retries get answered)",
    )
    args = ap.parse_args()
    if args.delay < 0:
        ap.error("--delay must be >= 0")
    px = Proxy(args.fw_pty, args.symlink, args.delay, args.lose_first_ack, args.baud)
    px.plug()
    say(f"link: {args.symlink}")

    def want(what):
        def handler(*_):
            px.want = what

        return handler

    signal.signal(signal.SIGUSR1, want("unplug"))
    signal.signal(signal.SIGUSR2, want("replug"))
    signal.signal(signal.SIGTERM, lambda *_: setattr(px, "stop", True))
    while not px.stop:
        if px.want == "unplug" and px.gs is not None:
            px.unplug()
            say("proxy: unplugged")
        elif px.want == "replug" and px.gs is None:
            say(f"proxy: replugged {px.plug()}")
        px.want = None
        px.step()
    if px.gs is not None:
        px.unplug()
    s = px.stats
    say(
        f"proxy: up {s['up']} B, down {s['down']} B, discarded {s['down_discarded']} B, "
        f"acks lost {s['acks_lost']}, plugs {s['plugs']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
