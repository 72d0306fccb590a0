"""The serial <-> LCM bridge: frames from the firmware are published on LCM under their channel
names; up channels from LCM (already signed by the tools) are framed and written to the link.

Threads: the reader owns the device (open, read, decode, publish, reconnect); the writer
drains a bounded queue to the device and adds the ground-station heartbeat; the caller's
thread handles LCM and only ever enqueues (never blocks on the link: a full queue drops the
frame and counts it).

Device gone (USB adapter pulled, reads fail with EIO/hang-up, the path disappears): the bridge
stays up and keeps serving LCM, says once that the device is gone and once that it is back
(with how long it was gone and how many commands it dropped meanwhile), and retries opening
the same path every ``reconnect_s``. Up frames are never kept for later: what is queued when
the device goes, and whatever arrives on LCM while it is gone, is dropped and counted
(``dropped_disconnected``), so a stale command (a DISARM or ARM meant for a moment long past)
never reaches the firmware after a replug; the tools see no ack and retry or fail (exit 4).
No heartbeat is sent while the device is gone, so an armed firmware trips (heartbeat), as it
must.

Heartbeat counters: with ``key`` the bridge signs ``gs_heartbeat_t`` at 5 Hz as sender
:data:`aeroctl.link.auth.BRIDGE_SENDER` (the counter's top byte), with the wall clock in
microseconds: the firmware keeps a replay window per sender, so a heartbeat never makes a
tool's command (sender 0, signed just before it) a replay, and no tool's clock can refuse the
heartbeats. (With one window for every sender the heartbeat had to lag the tools' clock and
follow the counters it forwarded; a tool whose clock was ahead then locked out everyone.)
Each heartbeat echoes the ``boot_id`` of the newest status whose tag the bridge verified: the
firmware takes its time (what "signed too far ahead" is measured against) only from a
heartbeat naming its current boot, so a frame recorded in an earlier boot cannot set it
(firmware/core/link.h, "The firmware's time"). Until the bridge has seen one (within the
firmware's 2 Hz status after a boot) its heartbeats name boot 0 and the firmware, still
without a time, takes no signed frame; a new boot id is said once in the log.

A bridge that cannot be used against the rig: any local process can publish
on the bus, and three 60 kB messages on a 921,600 Bd line kept the heartbeat off the wire long
enough to trip an armed rig. So, per up channel: a message whose size is not its type's (the
LCM types are fixed-size, signed ones plus the auth block) is never framed (``oversize``); a
token bucket limits each channel's rate (:data:`RATE_LIMITS`, ``rate``); the queue to the line
is bounded in frames and in bytes (:data:`QUEUE_BYTES`, ``queue_full``), so everything queued
leaves within a fraction of the heartbeat timeout at the board's baud; and the writer sends a
due heartbeat before it takes the next queued frame. Every drop is counted per channel and
reason (``drops``) and named in the summary and a log line (at most one per 5 s).

A wrong key is reported loudly, once each, and counted: signed frames from the tools that the
bridge's key does not verify (``unverified``: forwarded, the firmware judges them), and the
firmware's own auth-failure counter rising while the bridge sends heartbeats
(``firmware_auth_failures``: the firmware refuses what the bridge signs, so an armed firmware
will trip on heartbeat). Bytes the device buffered before the bridge opened it (frames of a
past moment: the firmware's outbox and the pty or UART queue fill while nobody reads) are
discarded for the first 0.2 s after opening, not published as new (``discarded_stale_bytes``);
commands are not forwarded before the drain ends either (the device is not "connected" yet).
"""

from __future__ import annotations

import queue
import sys
import threading
import time

from ..link import (
    ErrorKind,
    FrameDecoder,
    Signer,
    body_counter,
    frame_from_body,
    load_channels,
    new_message,
    signed_body,
)
from ..link.auth import AUTH_BYTES, BRIDGE_SENDER, SENDER_SHIFT, counter_time
from ..link.downauth import down_key, verified_boot_id
from .bus import close_lcm, LcmPump, lcm_url, open_lcm
from .client import DEFAULT_BAUD

HEARTBEAT_PERIOD_S = 0.2
QUEUE_FRAMES = 64
QUEUE_BYTES = 16384  # ~0.18 s of the line at 921,600 Bd: a heartbeat behind it stays in time
# per up channel: (frames per second, burst); the default for an unlisted up channel is DEFAULT_RATE
RATE_LIMITS = {
    # a tool's back-to-back requests (each answered within a few ticks: 60 status requests in
    # a row, no retries) must pass; 200 signed commands/s are ~a quarter of the line at 921,600 Bd
    "AEROCTL_COMMAND": (200.0, 50),
    "AEROCTL_GAIN_ENTRY": (25.0, 16),  # a whole 8-entry upload and its retries at once
    "AEROCTL_GS_HEARTBEAT": (20.0, 10),  # another ground station's heartbeat
    "AEROCTL_HIL_SENSOR": (2000.0, 200),  # one per control tick in HIL mode
}
DEFAULT_RATE = (20.0, 10)
STALE_DRAIN_S = 0.2  # after opening the device, what arrives this long is a past moment
MAX_AGE_S = 5.0  # a verified signed frame signed longer ago than this is not forwarded
MAX_AHEAD_US = 60_000_000  # nor one signed more than 60 s in the future (the firmware refuses
# one more than 5 s ahead of its time itself, answering NACK_CLOCK_AHEAD, which names the clock)


class Bridge:
    """The bridge of one serial device (``aeroctl bridge``): the module docstring says what it
    forwards, how it signs the heartbeat and what it does when the device goes.

    ``port`` is the device (a /dev/tty*, a pty or a socket:// URL), ``url`` the LCM bus, ``key``
    the rig key for the heartbeat (None: no heartbeat), ``max_age_s`` how old a signed frame may
    be to be forwarded. :meth:`run` serves until the duration is over or it is stopped.
    """

    def __init__(
        self,
        port: str,
        url: str | None = None,
        key: bytes | None = None,
        baudrate: int = DEFAULT_BAUD,
        reconnect_s: float = 0.5,
        log=None,
        max_age_s: float = MAX_AGE_S,
    ):
        self.port = port
        self.url = lcm_url(url)
        self.key = key
        self.signer = Signer(key, start=1) if key is not None else None
        self.baudrate = baudrate
        self.reconnect_s = reconnect_s
        self.max_age_us = int(max_age_s * 1e6)
        self._stale_note_at = 0.0
        self.table = load_channels()
        self.dec = FrameDecoder(rx_direction="down", table=self.table, decode_messages=False)
        self.log = log or (lambda text: (sys.stderr.write(f"bridge: {text}\n"), sys.stderr.flush()))
        self.q: queue.Queue = queue.Queue(maxsize=QUEUE_FRAMES)
        self.stop = threading.Event()
        self._ser = None
        self._gen = 0  # connection number: a frame queued for an earlier one is never written
        self._ser_lock = threading.Lock()
        self._counter_lock = threading.Lock()
        self._last_counter = 0
        self.drops: dict[str, int] = {}  # "CHANNEL reason" -> frames not forwarded
        self._bucket: dict[str, list[float]] = {}
        self._queued_bytes = 0
        self._drop_note_at = 0.0
        self.stats = {
            "published": 0,
            "forwarded": 0,
            "heartbeats": 0,
            "dropped_queue_full": 0,
            "dropped_oversize": 0,
            "dropped_rate": 0,
            "dropped_disconnected": 0,
            "dropped_stale": 0,
            "dropped_future": 0,
            "write_errors": 0,
            "connects": 0,
            "disconnects": 0,
            "unverified": 0,
            "firmware_auth_failures": 0,
            "discarded_stale_bytes": 0,
            "boots_seen": 0,
        }
        self._said: set[str] = set()  # the wrong-key lines, said once each
        self._auth_seen = None  # the firmware's auth-failure count last looked at
        self._auth_check_at = 0.0
        self._tlm_cls = self.table.get("AEROCTL_TELEMETRY").msg_class
        self._status_ch = self.table.get("AEROCTL_STATUS")
        self._down_key = down_key(key) if key is not None else None
        self.boot_id = 0  # the firmware's boot, from the newest verified status (0: none yet)
        self._pub_lc = open_lcm(self.url)
        self._sub_lc = open_lcm(self.url)
        self._subs = [self._sub_lc.subscribe(ch.name, self._on_up) for ch in self.table if ch.direction == "up"]

    # -- LCM -> link ------------------------------------------------------------------------
    def _on_up(self, channel: str, data: bytes) -> None:
        ch = self.table.by_name[channel]
        want = ch.lcm_size + (AUTH_BYTES if ch.signed else 0)
        if len(data) != want:  # the types are fixed-size: anything else is not a request
            self._drop(channel, "oversize" if len(data) > want else "undersize", "dropped_oversize")
            return
        if not self._take_token(channel):
            self._drop(channel, "rate", "dropped_rate")
            return
        c = body_counter(ch, data, self.key) if ch.signed and self.key is not None else None
        if c is not None and not self._fresh(channel, c):
            return
        if ch.signed and self.key is not None and c is None:
            self.stats["unverified"] += 1
            self._say_once(
                "unverified",
                f"forwarding {channel} frames whose signature this bridge's key "
                "does not verify (signed with another key than --key-file/$AEROCTL_KEY_FILE?): "
                "the firmware refuses them if the bridge has the rig's key; counted in unverified",
            )
        self._enqueue((frame_from_body(ch, data), c), channel)

    def _take_token(self, channel: str) -> bool:
        rate, burst = RATE_LIMITS.get(channel, DEFAULT_RATE)
        now = time.monotonic()
        b = self._bucket.setdefault(channel, [float(burst), now])
        b[0] = min(float(burst), b[0] + (now - b[1]) * rate)
        b[1] = now
        if b[0] < 1.0:
            return False
        b[0] -= 1.0
        return True

    def _drop(self, channel: str, reason: str, stat: str | None = None) -> None:
        key = f"{channel} {reason}"
        self.drops[key] = self.drops.get(key, 0) + 1
        if stat:
            self.stats[stat] += 1
        if time.monotonic() >= self._drop_note_at:  # one line per 5 s at most
            self._drop_note_at = time.monotonic() + 5.0
            self.log(f"not forwarding {channel}: {reason} (counted; drops so far: {self.drops_text()})")

    def drops_text(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in sorted(self.drops.items())) or "none"

    def _fresh(self, channel: str, counter: int) -> bool:
        """A verified signed frame's counter is its signing time [us]: one signed long ago is a
        replay (an ``lcm-logplayer`` of a recorded log, which the firmware would accept after a
        reboot: its replay counter is RAM-only), one from the future would lock the firmware's
        replay counter ahead of every tool's clock. Neither is forwarded; both are counted."""
        now = time.time_ns() // 1000
        counter = counter_time(counter)  # the sender's signing time
        if counter < now - self.max_age_us:
            kind, what = "dropped_stale", f"signed {(now - counter) / 1e6:.1f} s ago (a replayed log?)"
        elif counter > now + MAX_AHEAD_US:
            kind, what = "dropped_future", f"signed {(counter - now) / 1e6:.0f} s in the future (a wrong clock?)"
        else:
            return True
        self.stats[kind] += 1
        key = f"{channel} {kind.removeprefix('dropped_')}"
        self.drops[key] = self.drops.get(key, 0) + 1
        if time.monotonic() >= self._stale_note_at:  # one line per 5 s at most
            self._stale_note_at = time.monotonic() + 5.0
            self.log(f"not forwarding {channel}: {what}; counted in {kind}")
        return False

    def _say_once(self, what: str, text: str) -> None:
        if what not in self._said:
            self._said.add(what)
            self.log(text)

    def _watch_auth(self, lcm_bytes: bytes) -> None:
        """Twice a second: the firmware's auth-failure counter; a rise while this bridge sends
        heartbeats means the firmware refuses what it signs."""
        now = time.monotonic()
        if now < self._auth_check_at:
            return
        self._auth_check_at = now + 0.5
        try:
            n = self._tlm_cls.decode(lcm_bytes).auth_failure_count
        except (ValueError, KeyError):
            return
        before, self._auth_seen = self._auth_seen, n
        if before is None or n <= before or self.signer is None:
            return
        self.stats["firmware_auth_failures"] += n - before
        self._say_once(
            "auth",
            f"the firmware refuses signed frames: its auth-failure count rose {before} -> {n} "
            "while this bridge sends heartbeats; the rig key differs from --key-file/"
            "$AEROCTL_KEY_FILE (an armed firmware trips on heartbeat); counted in "
            "firmware auth failures",
        )

    def _note_boot(self, lcm_bytes: bytes) -> None:
        """The boot id of a status with the firmware's tag: what the heartbeats echo."""
        if self._down_key is None:
            return
        b = verified_boot_id(self._down_key, self._status_ch.id, lcm_bytes, self._status_ch.msg_class)
        if b is None or b == self.boot_id:
            return
        self.log(f"firmware boot {b}" + (f" (was {self.boot_id}: it restarted)" if self.boot_id else ""))
        self.boot_id = b
        self.stats["boots_seen"] += 1

    def _enqueue(self, frame: tuple[bytes, int | None], channel: str = "?") -> None:
        if self._ser is None:
            self.stats["dropped_disconnected"] += 1
            key = f"{channel} disconnected"
            self.drops[key] = self.drops.get(key, 0) + 1
            return
        if self._queued_bytes + len(frame[0]) > QUEUE_BYTES:
            self._drop(channel, "queue_full", "dropped_queue_full")
            return
        try:
            self.q.put_nowait((self._gen, frame))
            with self._counter_lock:
                self._queued_bytes += len(frame[0])
        except queue.Full:
            self._drop(channel, "queue_full", "dropped_queue_full")

    def heartbeat_frame(self, seq: int) -> bytes:
        ch = self.table.get("AEROCTL_GS_HEARTBEAT")
        msg = new_message("gs_heartbeat_t")
        msg.utime, msg.seq = time.time_ns() // 1000, seq & 0x7FFFFFFF
        msg.boot_id = self.boot_id
        with self._counter_lock:
            c = max(self._last_counter + 1, time.time_ns() // 1000)
            self._last_counter = c
        c |= BRIDGE_SENDER << SENDER_SHIFT
        return frame_from_body(ch, signed_body(ch, msg.encode(), self.signer, counter=c))

    def _writer(self) -> None:
        import serial

        hb_next, hb_seq = time.monotonic(), 0
        while not self.stop.is_set():
            # a due heartbeat goes first, ahead of any queued frame (its replay window is its
            # own: it never makes a queued command a replay)
            now = time.monotonic()
            if self.signer is not None and now >= hb_next and self._ser is not None:
                hb_next = now + HEARTBEAT_PERIOD_S
                self._write(self.heartbeat_frame(hb_seq), serial)
                hb_seq += 1
                self.stats["heartbeats"] += 1
            frame = None
            try:
                gen, frame = self.q.get(timeout=0.02)
                with self._counter_lock:
                    self._queued_bytes -= len(frame[0])
                if gen != self._gen:  # queued before the device went (a race with the drain)
                    frame = None
                    self.stats["dropped_disconnected"] += 1
            except queue.Empty:
                pass
            if frame is not None:
                data, counter = frame
                if self._write(data, serial):
                    self.stats["forwarded"] += 1

    def _write(self, frame: bytes, serial) -> bool:
        ser = self._ser
        if ser is None:
            self.stats["dropped_disconnected"] += 1
            return False
        try:
            ser.write(frame)
            return True
        except (serial.SerialException, OSError):
            self.stats["write_errors"] += 1  # the reader notices and reconnects
            return False

    # -- link -> LCM ------------------------------------------------------------------------
    def _open(self):
        import serial

        try:
            return serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0.05, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError):
            return None

    def _drain_stale(self, ser, serial) -> int:
        """Read and drop what arrives in the first STALE_DRAIN_S after opening: frames the
        device (the kernel's pty queue, the firmware's 4 KiB outbox, a board's UART ring)
        queued while nobody read them, telemetry of a past moment that must not be published
        as new. Returns the bytes dropped."""
        n = 0
        end = time.monotonic() + STALE_DRAIN_S
        try:
            ser.reset_input_buffer()
            while time.monotonic() < end and not self.stop.is_set():
                n += len(ser.read(max(1, ser.in_waiting)))
        except (serial.SerialException, OSError, ValueError):
            pass  # the reader loop notices a dead device
        self.dec._bulk = b""
        return n

    def _reader(self) -> None:
        import serial

        waiting_said = False
        lost_at = None  # monotonic time the device went, while it is gone
        dropped_before = 0
        while not self.stop.is_set():
            ser = self._open()
            if ser is None:
                if not waiting_said and lost_at is None:  # after a loss, the loss line said it
                    self.log(f"waiting for {self.port}")
                waiting_said = True
                self.stop.wait(self.reconnect_s)
                continue
            waiting_said = False
            stale = self._drain_stale(ser, serial)
            if stale:
                self.stats["discarded_stale_bytes"] += stale
                self.log(f"discarded {stale} bytes {self.port} had buffered before the bridge opened it")
            self.stats["connects"] += 1
            with self._ser_lock:
                self._gen += 1
                self._ser = ser
            if lost_at is None:
                self.log(f"connected to {self.port}")
            else:
                n = self.stats["dropped_disconnected"] - dropped_before
                self.log(
                    f"reconnected to {self.port}: back after {time.monotonic() - lost_at:.1f} s; "
                    f"{n} command frame{'s' if n != 1 else ''} dropped while it was gone"
                )
                lost_at = None
            try:
                while not self.stop.is_set():
                    data = ser.read(max(1, ser.in_waiting))
                    if data:
                        for r in self.dec.feed_bulk(data):
                            self._pub_lc.publish(r.channel.name, r.lcm_bytes)
                            self.stats["published"] += 1
                            if r.channel.name == "AEROCTL_TELEMETRY":
                                self._watch_auth(r.lcm_bytes)
                            elif r.channel.name == "AEROCTL_STATUS":
                                self._note_boot(r.lcm_bytes)
            except (serial.SerialException, OSError) as exc:
                self.stats["disconnects"] += 1
                lost_at = time.monotonic()
                dropped_before = self.stats["dropped_disconnected"]
                self.log(
                    f"lost {self.port} ({exc}): device gone; dropping commands until it is back, retrying to open it"
                )
            finally:
                with self._ser_lock:
                    self._ser = None
                try:
                    ser.close()
                except (serial.SerialException, OSError):
                    pass
                while True:  # stale requests are not sent to a new firmware
                    try:
                        _, fr = self.q.get_nowait()  # (the writer may take the last one first)
                    except queue.Empty:
                        break
                    with self._counter_lock:
                        self._queued_bytes -= len(fr[0])
                    self.stats["dropped_disconnected"] += 1

    # -- run ----------------------------------------------------------------------------------
    def errors(self) -> dict:
        return {k.name.lower(): v for k, v in self.dec.errors.items()}

    def summary(self) -> str:
        err = ", ".join(f"{k} {v}" for k, v in self.errors().items() if v) or "none"
        s = self.stats
        return (
            f"published {s['published']}, forwarded {s['forwarded']}, heartbeats "
            f"{s['heartbeats']}, dropped (stale {s['dropped_stale']}, future {s['dropped_future']}, "
            f"queue full {s['dropped_queue_full']}, disconnected "
            f"{s['dropped_disconnected']}, oversize {s['dropped_oversize']}, rate {s['dropped_rate']}, "
            f"write errors {s['write_errors']}), reconnects "
            f"{max(0, s['connects'] - 1)}; drops by channel: {self.drops_text()}; unverified {s['unverified']}, "
            f"firmware auth failures {s['firmware_auth_failures']}, discarded stale bytes "
            f"{s['discarded_stale_bytes']}; link errors: {err}"
        )

    def run(self, duration_s: float | None = None, stats_period_s: float = 10.0) -> None:
        threads = [
            threading.Thread(target=f, name=f"bridge-{f.__name__}", daemon=True) for f in (self._reader, self._writer)
        ]
        for t in threads:
            t.start()
        self.log(
            f"{self.port} <-> {self.url}"
            + ("" if self.signer else " (no key: not sending the ground-station heartbeat)")
        )
        start = time.monotonic()
        next_stats = start + stats_period_s
        pump = LcmPump(self._sub_lc)
        try:
            while not self.stop.is_set():
                if not pump.handle(50):  # EINTR: the signal handler runs right after this
                    continue
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                if now >= next_stats:
                    next_stats = now + stats_period_s
                    self.log(self.summary())
        finally:
            self.stop.set()
            for t in threads:
                t.join(timeout=2.0)
            close_lcm(self._sub_lc, self._subs)  # the subscription's sockets (bus.close_lcm)
            self._subs = []
            self.log("stopped: " + self.summary())


__all__ = ["Bridge", "ErrorKind"]
