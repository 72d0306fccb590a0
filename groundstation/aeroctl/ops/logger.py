"""``aeroctl log``: record the bus to a run folder.

``RUN/lcm.log``       every AEROCTL_* event (``lcm-logplayer`` replays it)
``RUN/telemetry.rrd`` telemetry in batched rerun columns (entities of :data:`aeroctl.rrd.ENTITIES`)
``RUN/summary.json``  duration, messages per channel, tick gaps, firmware restarts, dropped frames

Rows are buffered for at most ``FLUSH_S`` (or ``FLUSH_ROWS`` rows) and then sent as one column
batch, so the logger keeps up with the full tick rate; the event log is written as events
arrive. Stopping (Ctrl-C, SIGTERM, ``duration``) flushes both, so nothing received is lost; a
SIGKILL loses at most the last ``FLUSH_S`` of the rrd (the event log has them).

Rate: on a udpm:// bus (every real one) the C receiver (:mod:`aeroctl.ops.logrx`) reads the
socket on its own thread in batches and hands over whole buffers of events already in the
event-log format: Python does nothing per message. Each take goes to the event log as it is,
its telemetry is decoded with one ``np.frombuffer`` (the fingerprint checked per message) and
its other events (status, anything else on AEROCTL_*) are counted one by one; the records go
straight into one batch of ``FLUSH_ROWS``, logged when full. 3.5-4.7 us of CPU per message in
all threads at 50k msg/s (the receive thread ~1.2, the Python loop ~1.4-1.7, most of it
rerun's encoding of the batches, rerun's file writer ~1), against 12.5-16 us through
lcm-python (LCM's own receive thread ~4 and its notify pipe and dispatch ~4 of syscalls per
message, the Python callback ~3): ``make bench`` measures both. What the C receiver loses is
counted in the summary (``receiver``): its buffer full, the kernel's drops on its socket.

Elsewhere (memq://, another transport, or the C library not built: one line says so on a udpm
URL) lcm-python's subscription receives: per message only the event log, a count and a
size/fingerprint check run; telemetry is decoded a batch at a time (:class:`BatchDecoder`).
The receive loop handles what is queued in bursts (``HANDLE_BURST``) and, when a burst empties
the queue, sleeps ``IDLE_S`` instead of waking for every message. The LCM queue holds
``QUEUE_CAPACITY`` messages and the socket asks for an 8 MiB receive buffer (both receivers),
so a logger that is not scheduled for a moment finds its messages still there; on stop it
handles what has arrived (at most ``DRAIN_S``).

Storage fails loud: the event log is written by :class:`EventLogWriter` (the
LCM log format, whole events written with ``os.write`` every 64 KiB and with every batch, so a
write error is seen at once, not at close); the logger refuses to start with less than twice ``reserve_mb`` free on
the run folder's file system, looks at the free space every quarter reserve written, and stops,
after closing both files, when it falls below ``reserve_mb`` or a write fails: one line
(``StorageError``, exit code 6) naming the file system or the file and the error, and
everything recorded until then readable (the rrd is closed while there is still room for it;
the event log is cut back to its last whole event).

Memory is bounded by the configuration, not by the length of the recording
(:func:`memory_bound_bytes`: with the C receiver 68.9 MiB, its two buffers and one take's
records; with lcm-python's 59.5 MiB, a full LCM queue; and in both two batches of
``FLUSH_ROWS`` rows and the allocator's arenas): a batch is at most ``FLUSH_ROWS`` rows (+ one
burst with lcm-python's receiver), and each batch waits
until rerun's file sink has written the one before it (the sink writes on its own thread from
an unbounded queue: without the wait a 50k msg/s flood piled batches up in it). The rrd ends
without rerun's chunk manifest (footer): to write one, rerun's file sink keeps a few hundred
bytes per chunk (one per entity per batch) until the file is closed, 7 MiB an hour of 100 Hz
telemetry in the one-hour ``make soak`` (RELIABILITY.md, F8). The file is a whole recording
without it (read by a scan; ``rerun rrd optimize telemetry.rrd -o out.rrd`` compacts the
chunks and adds one).
"""

from __future__ import annotations

import json
import struct
import shutil
import os
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import StorageError, UserError
from ..link import load_channels, unpack_name
from .bus import LcmPump, close_lcm, lcm_url, open_lcm, with_recv_buffer

FLUSH_S = 2.0
# A batch is at most this many rows (0.2 s at 50k msg/s; 2 s of a 1 kHz stream stay one batch of
# 2,000): one batch peaks at ~1-1.4 KiB a row (raw, decoded, rerun's copy); 100,000-row batches
# took the logger's memory up by ~90-120 MiB in a flood. rerun keeps a few hundred bytes per
# chunk (~0.3 KiB, 11 per batch) until close: ~16 KB/s at a sustained 50k msg/s, a few MB an
# hour at 1 kHz (2 s batches; make soak).
FLUSH_ROWS = 10_000
# Messages LCM may queue for the logger between two handle() calls (its default is 30, which
# lost frames at 2 kHz): 1.3 s of a 50k msg/s flood, ~26 MiB when full (~400 B a message). On a
# loaded machine the logger falls behind a 50k msg/s flood by up to ~1.3 s at times and catches
# up (32,768 lost 7-9 % of a 12 s flood there).
QUEUE_CAPACITY = 65536
# Messages handled per turn of the receive loop before its bookkeeping (flush, progress, stop);
# when a turn empties the queue the loop sleeps IDLE_S (1 ms holds 50 messages at 50k msg/s).
HANDLE_BURST = 1024
IDLE_S = 0.001
DRAIN_S = 5.0  # at most this long to handle what is queued when told to stop
# Socket receive buffer the logger asks for (udpm): 8 MiB, ~0.2 s of a 50k msg/s flood while
# the logger is not scheduled (the kernel grants at most net.core.rmem_max).
RECV_BUFFER_BYTES = 8 << 20
# What the logger's memory may grow by while it records (RssAnon, `make bench`'s flood and
# tests/groundstation/ops/test_logger_memory.py): a full LCM queue (measured 392-415 B per
# queued telemetry message: LCM's ring-buffer slot, its buffer record, the ring's 1.5x growth)
# plus two batches (one collected and decoded, ~1.0-1.4 KiB a row at its peak, while rerun's
# file sink writes the one before) plus the allocator's arenas. Nothing in it grows with the
# number of messages (the rrd has no footer, whose manifest would keep ~0.3 KiB a chunk).
QUEUE_BYTES_PER_MSG = 512
BATCH_BYTES_PER_ROW = 2048
BASE_BYTES = 8 << 20
# The C receiver (aeroctl.ops.logrx; the default on udpm:// URLs): the event-log room of each of
# its two buffers (a telemetry event is 184 B: 8 MiB hold ~45,000 of them, 0.9 s of a 50k msg/s
# flood while Python does not take), its sleep after it read the socket empty (2 ms: ~100
# datagrams a read at 50k msg/s instead of a wake-up each), how long a take waits for a first
# event, and the loop's sleep after a take that had some (a take of ~1,000 at 50k msg/s, ~20 at
# 1 kHz: Python's work per take, not per message). The wake-ups are most of the logger's fixed
# cost (~50 ms of CPU a second at 10k msg/s with 1 ms and 10 ms). Its memory: the two buffers with their
# telemetry areas and indexes, 64 datagram buffers of 64 KiB, 1 MiB for fragmented messages.
RX_BUFFER_BYTES = 8 << 20
RX_IDLE_US = 2000
TAKE_WAIT_MS = 50
TAKE_IDLE_S = 0.02
RX_FIXED_BYTES = 64 * 65536 + (1 << 20)
RECEIVERS = ("auto", "c", "lcm")


def rx_buffers_bytes(buf_bytes: int | None = None, tlm_size: int = 139, channel: str = "AEROCTL_TELEMETRY") -> int:
    """What the C receiver holds at most: logrx.c's allocations (two buffers, each with the
    telemetry payloads of as many events as fit in it and an index of 4 B per smallest event,
    plus ``RX_FIXED_BYTES``) and the logger's copy of the records of one whole take.

    Parameters
    ----------
    buf_bytes : int or None
        The event-log room of each buffer [bytes] (None: ``RX_BUFFER_BYTES``).
    tlm_size : int
        The encoded telemetry message's size [bytes].
    channel : str
        The telemetry channel.

    Returns
    -------
    int
        The bound [bytes].
    """
    b = RX_BUFFER_BYTES if buf_bytes is None else buf_bytes
    tlm = (b // (28 + len(channel) + tlm_size) + 1) * tlm_size + 1
    return 2 * (b + tlm + 4 * (b // 29 + 1)) + RX_FIXED_BYTES + tlm


def memory_bound_bytes(queue: int | None = None, rows: int | None = None, receiver: str = "lcm") -> int:
    """The bound on the logger's memory growth while it records (the comments above its
    constants say what each term holds).

    Parameters
    ----------
    queue : int or None
        The LCM queue's capacity [messages] (None: ``QUEUE_CAPACITY``), with lcm-python's
        receiver.
    rows : int or None
        The most rows of a batch (None: ``FLUSH_ROWS``).
    receiver : str
        ``"lcm"`` (lcm-python's receiver: its queue) or ``"c"`` (the C receiver: its buffers,
        :func:`rx_buffers_bytes`; no LCM queue).

    Returns
    -------
    int
        The bound [bytes] on the growth of the logger's anonymous resident set.
    """
    q = QUEUE_CAPACITY if queue is None else queue
    r = FLUSH_ROWS if rows is None else rows
    held = rx_buffers_bytes() if receiver == "c" else q * QUEUE_BYTES_PER_MSG
    return held + r * BATCH_BYTES_PER_ROW + BASE_BYTES


TLM_FIELDS = (
    "tick",
    "time_us",
    "y_plunge_m",
    "y_pitch_rad",
    "flap_cmd_rad",
    "flap_applied_rad",
    "servo_pulse_us",
    "safety_state",
    "error_bits",
    "trip_reason",
    "frames_dropped_count",
    "crc_error_count",
    "tick_overrun_count",
    "auth_failure_count",
)
N_XHAT = 16
RESERVE_MB = 32  # stop below this much free space; refuse to start below twice it
LCM_SYNC = 0xEDA1DA01


def _whole_events(view, n: int) -> int:
    """The bytes of the whole events at the start of the first ``n`` bytes of ``view`` (events
    in the LCM log format, walked by their lengths)."""
    pos = 0
    while pos + 28 <= n:
        end = (
            pos
            + 28
            + int.from_bytes(view[pos + 20 : pos + 24], "big")
            + int.from_bytes(view[pos + 24 : pos + 28], "big")
        )
        if end > n:
            break
        pos = end
    return pos


class EventLogWriter:
    """The LCM event log format (what ``lcm.EventLog`` and ``lcm-logplayer`` read), written with
    ``os.write`` of whole events, so every error surfaces as an ``OSError`` at the write that
    failed (lcm.EventLog's buffered writes hid a full disk until close).

    Each event: sync word, event number, timestamp (us), channel length, data length (big
    endian), channel, data. Events are collected in memory up to ``BUFFER_BYTES`` and then
    written in one call; ``good`` is the size of the whole events on the file, advanced only
    when a write completed. A write that fails (or stays short) cuts the file back to the last
    whole event that reached it, so a reader never meets a torn event, and everything written
    before the error stays readable; after it the writer takes no more events.
    """

    BUFFER_BYTES = 1 << 16

    def __init__(self, path: Path):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        self.buf = bytearray()
        self.n = 0
        self.good = 0  # bytes of whole events known to be on the file
        self.failed = False

    def write_event(self, utime: int, channel: str, data: bytes) -> None:
        if self.failed:
            raise OSError(f"{self.path}: an earlier write failed")
        ch = channel.encode()
        self.buf += struct.pack(">IqqII", LCM_SYNC, self.n, utime, len(ch), len(data))
        self.buf += ch
        self.buf += data
        self.n += 1
        if len(self.buf) >= self.BUFFER_BYTES:
            self.flush()

    def write_events(self, chunk, n: int) -> None:
        """``n`` whole events already in the format (numbered from ``self.n``: the C receiver's
        buffers), collected as :meth:`write_event` does; a chunk of ``BUFFER_BYTES`` or more
        is written at once from where it is (no copy)."""
        if self.failed:
            raise OSError(f"{self.path}: an earlier write failed")
        self.n += n
        if len(chunk) < self.BUFFER_BYTES:
            self.buf += chunk
            if len(self.buf) >= self.BUFFER_BYTES:
                self.flush()
            return
        self.flush()
        self._write_all(memoryview(chunk))

    def _write_all(self, view: memoryview) -> None:
        """Write ``view`` whole, or cut the file back to its whole events and raise."""
        off = 0
        try:
            while off < len(view):
                k = os.write(self.fd, view[off:])
                if k <= 0:
                    raise OSError(f"{self.path}: write wrote nothing")
                off += k
        except OSError:
            self.failed = True
            keep = self.good + _whole_events(view, off)  # what reached the file, to its last whole event
            try:
                os.ftruncate(self.fd, keep)
                self.good = keep
            except OSError:
                pass
            raise
        self.good += off

    def flush(self) -> None:
        if self.failed or not self.buf:
            return
        view = memoryview(self.buf)
        try:
            self._write_all(view)
        finally:
            view.release()
        self.buf.clear()

    def close(self) -> None:
        """Write what is collected (unless a write failed) and close; a failure here cuts the
        file back to its whole events too (and is raised)."""
        try:
            self.flush()
        finally:
            os.close(self.fd)


# LCM primitive -> numpy type of its encoding (LCM is big-endian, packed).
_LCM_NUMPY = {
    "int8_t": "i1",
    "int16_t": ">i2",
    "int32_t": ">i4",
    "int64_t": ">i8",
    "float": ">f4",
    "double": ">f8",
    "byte": "u1",
    "boolean": "i1",
}


def lcm_dtype(cls) -> np.dtype:
    """The numpy dtype of an LCM type's encoded bytes: the 8-byte fingerprint, then the fields
    in order (from the generated class's ``__slots__``, ``__typenames__``, ``__dimensions__``).

    Only fixed-size types of primitives have one (every type of this protocol); anything else
    raises ``ValueError``.

    Parameters
    ----------
    cls : type
        A generated LCM message class, e.g. ``telemetry_t``.

    Returns
    -------
    numpy.dtype
        A packed, big-endian structured dtype, one record per encoded message.
    """
    fields = [("_fingerprint", "V8")]
    for name, tname, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        base = _LCM_NUMPY.get(tname)
        if base is None or (dims and not all(isinstance(d, int) for d in dims)):
            raise ValueError(f"{cls.__name__}.{name}: {tname} is not a fixed-size primitive")
        fields.append((name, base, tuple(dims)) if dims else (name, base))
    return np.dtype(fields)


class BatchDecoder:
    """Decode many encoded messages of one LCM type with one ``np.frombuffer`` (0.3 us per
    message against ~8 us for the generated ``decode``).

    ``accept(data)`` is the per-message check (size and fingerprint, what ``decode`` checks);
    ``decode(list_of_bytes)`` returns a structured array with one record per message.
    """

    def __init__(self, cls):
        self.dtype = lcm_dtype(cls)
        self.size = self.dtype.itemsize
        self.fingerprint = cls._get_packed_fingerprint()

    def accept(self, data: bytes) -> bool:
        return len(data) == self.size and data[:8] == self.fingerprint

    def decode(self, blobs: list[bytes]) -> np.ndarray:
        return np.frombuffer(b"".join(blobs), dtype=self.dtype)


def telemetry_row(m) -> tuple:
    """One decoded ``telemetry_t`` as the tuple :func:`telemetry_columns` reads.

    Parameters
    ----------
    m : telemetry_t
        The message.

    Returns
    -------
    tuple
        The :data:`TLM_FIELDS` values, the observer states ``xhat`` and ``n_states``.
    """
    return tuple(getattr(m, f) for f in TLM_FIELDS) + tuple(m.xhat) + (m.n_states,)


def telemetry_columns(rows, tick_hz: float | None = None) -> dict[str, np.ndarray]:
    """Telemetry -> named columns in the run-file/rrd vocabulary.

    ``t_s`` is the control tick over the tick rate (``status_t.tick_rate_hz``; 1000 Hz until a
    status says otherwise): the samples of the loop, uniformly spaced. The firmware's own
    clock (``time_us``, wall time on the host build, which a loaded PC makes jitter) is kept
    as ``fw_time_s``.

    Parameters
    ----------
    rows : list of tuple or numpy.ndarray
        :func:`telemetry_row` tuples, or a structured array from :class:`BatchDecoder`.
    tick_hz : float or None
        The firmware's tick rate [Hz] (None: 1000).

    Returns
    -------
    dict of str to numpy.ndarray
        ``tick``, ``t_s``, ``fw_time_s``, the measurements, flap and pulse, state, trip reason,
        error bits, the link counters and ``xhat_0`` .. ``xhat_15``.
    """
    if isinstance(rows, np.ndarray) and rows.dtype.names:
        c = {f: rows[f].astype(float) for f in TLM_FIELDS}
        xh = rows["xhat"].astype(float).reshape(len(rows), -1)
    else:
        a = np.array(rows, dtype=float).reshape(len(rows), len(TLM_FIELDS) + N_XHAT + 1)
        c = {f: a[:, i] for i, f in enumerate(TLM_FIELDS)}
        xh = a[:, len(TLM_FIELDS) : len(TLM_FIELDS) + N_XHAT]
    cols = {
        "tick": c["tick"].astype(np.int64),
        "t_s": c["tick"] / float(tick_hz or 1000.0),
        "fw_time_s": c["time_us"] / 1e6,
        "y_h_m": c["y_plunge_m"],
        "y_alpha_rad": c["y_pitch_rad"],
        "flap_cmd_rad": c["flap_cmd_rad"],
        "flap_applied_rad": c["flap_applied_rad"],
        "servo_pulse_us": c["servo_pulse_us"],
        "safety_state": c["safety_state"],
        "trip_reason": c["trip_reason"],
        "error_bits": c["error_bits"],
        "frames_dropped_count": c["frames_dropped_count"],
        "crc_error_count": c["crc_error_count"],
        "tick_overrun_count": c["tick_overrun_count"],
        "auth_failure_count": c["auth_failure_count"],
    }
    for i in range(N_XHAT):
        cols[f"xhat_{i}"] = xh[:, i]
    return cols


def _gaps_from_steps(steps: Counter, n_frames: int, restarts: int, decimation: int | None) -> dict:
    pos = {d: n for d, n in steps.items() if d > 0}
    if decimation is None:
        # the most common step; ties go to the smaller one (as np.bincount(...).argmax())
        decimation = min(pos, key=lambda d: (-pos[d], d)) if pos else 0
    gaps = {d: n for d, n in pos.items() if decimation and d > decimation}
    return {
        "frames": int(n_frames),
        "decimation_ticks": int(decimation),
        "gaps": int(sum(gaps.values())),
        "missing_frames": int(sum((d // decimation - 1) * n for d, n in gaps.items())) if decimation else 0,
        "irregular_steps": int(sum(n for d, n in pos.items() if d % decimation)) if decimation else 0,
        "restarts": int(restarts),
    }


class _Rate:
    """The decimation in force along a tick sequence, and the gaps measured against it.

    ``aeroctl telemetry --every N`` changes the decimation during a run: the firmware sends a
    frame on the tick the command arrives (its countdown restarts there, a step no longer than
    the old decimation) and every N ticks from then on. A step that repeats is the rate from
    there on, not a gap; a step longer than the rate in force that does not repeat is a gap
    (step // rate - 1 frames missing); a short step followed by a new rate is the change, one
    followed by the old rate is irregular, as is a gap that is not a multiple of the rate. One
    step of look-ahead (``pend``): a run that ends on its first step at a new, longer rate
    counts that step as a gap.
    """

    def __init__(self):
        self.rate = None  # the decimation in force [ticks]
        self.pend = None  # a step unlike the rate, classified by the next one
        self.gaps = self.missing = self.irregular = 0

    def _resolve(self, p: int, nxt: int | None, acc: list) -> None:
        if p > self.rate:
            acc[0] += 1
            acc[1] += p // self.rate - 1
            acc[2] += 1 if p % self.rate else 0
        elif nxt is None or nxt == self.rate:
            acc[2] += 1  # an odd short step inside a steady rate

    def step(self, d: int) -> None:
        if self.rate is None:
            self.rate = d
            return
        if self.pend is not None:
            p, self.pend = self.pend, None
            if d == p:
                self.rate = d  # the new rate (a short transition step came before it)
                return
            acc = [0, 0, 0]
            self._resolve(p, d, acc)
            self.gaps, self.missing, self.irregular = (
                self.gaps + acc[0],
                self.missing + acc[1],
                self.irregular + acc[2],
            )
        if d != self.rate:
            self.pend = d

    def restart(self) -> None:
        """A firmware restart: the step before it is judged without a next one."""
        if self.pend is not None:
            acc = [0, 0, 0]
            self._resolve(self.pend, None, acc)
            self.gaps, self.missing, self.irregular = (
                self.gaps + acc[0],
                self.missing + acc[1],
                self.irregular + acc[2],
            )
            self.pend = None

    def figures(self) -> tuple[int, int, int, int]:
        """(rate, gaps, missing, irregular) as if the sequence ended here (nothing changes)."""
        acc = [self.gaps, self.missing, self.irregular]
        if self.pend is not None:
            self._resolve(self.pend, None, acc)
        return (self.rate or 0, *acc)


def tick_gaps(ticks, decimation: int | None = None) -> dict:
    """Continuity of a telemetry tick sequence.

    Parameters
    ----------
    ticks : array_like of int
        The frames' ticks, in arrival order.
    decimation : int or None
        Ticks between frames. Given, every step longer than it is a gap (``missing`` frames =
        step/decimation - 1 summed). By default it is the decimation in force along the
        sequence, which ``aeroctl telemetry --every N`` changes during a run (see
        :class:`_Rate`: a new rate is not a gap). A step <= 0 is a firmware restart (the tick
        counter starts again).

    Returns
    -------
    dict
        ``frames``, ``decimation_ticks`` (the decimation in force at the end, or the one
        given), ``gaps``, ``missing_frames``, ``irregular_steps`` (steps that are not a
        multiple of the decimation, or short steps within a steady rate) and ``restarts``.
    """
    tr = TickTracker()
    tr.add_many(np.asarray(ticks, dtype=np.int64))
    return tr.summary(decimation)


class TickTracker:
    """:func:`tick_gaps` of a sequence fed one tick at a time, in memory that does not grow with
    its length (a histogram of the steps between frames, which has a handful of entries, and
    the rate in force)."""

    def __init__(self):
        self.steps: Counter = Counter()
        self.rate = _Rate()
        self.frames = 0
        self.restarts = 0
        self.first = self.last = None

    def add(self, tick: int) -> bool:
        """Count ``tick``; True when it restarts the sequence (not after the previous one)."""
        restart = self.last is not None and tick <= self.last
        if restart:
            self.restarts += 1
            self.rate.restart()
        elif self.last is not None:
            self.steps[tick - self.last] += 1
            self.rate.step(tick - self.last)
        if self.first is None:
            self.first = tick
        self.last = tick
        self.frames += 1
        return restart

    def add_many(self, ticks: np.ndarray) -> np.ndarray:
        """Count a batch of ticks in order (as many :meth:`add` calls, vectorised over the steps
        at the rate in force); returns the indices in ``ticks`` where the sequence restarts."""
        t = np.asarray(ticks, dtype=np.int64)
        if len(t) == 0:
            return np.zeros(0, dtype=np.int64)
        prev = np.concatenate(([t[0] if self.last is None else self.last], t[:-1]))
        d = t - prev
        restart = d <= 0
        if self.last is None:
            restart[0] = False
        steps = d[~restart & (d > 0)]
        vals, counts = np.unique(steps, return_counts=True)
        for v, n in zip(vals.tolist(), counts.tolist()):
            self.steps[v] += n
        # the rate: in Python only where a step differs from the rate in force, or restarts
        first = 0 if self.last is not None else 1
        i = first
        r = self.rate
        while i < len(d):
            if r.rate is not None and r.pend is None:
                odd = np.flatnonzero(restart[i:] | (d[i:] != r.rate))
                if len(odd) == 0:
                    break
                i += int(odd[0])
            if restart[i]:
                r.restart()
            else:
                r.step(int(d[i]))
            i += 1
        idx = np.flatnonzero(restart)
        self.restarts += len(idx)
        if self.first is None:
            self.first = int(t[0])
        self.last = int(t[-1])
        self.frames += len(t)
        return idx

    def summary(self, decimation: int | None = None) -> dict:
        if decimation is not None:
            return _gaps_from_steps(self.steps, self.frames, self.restarts, decimation)
        rate, gaps, missing, irregular = self.rate.figures()
        return {
            "frames": int(self.frames),
            "decimation_ticks": int(rate),
            "gaps": int(gaps),
            "missing_frames": int(missing),
            "irregular_steps": int(irregular),
            "restarts": int(self.restarts),
        }


class TelemetryLogger:
    """The recorder of ``aeroctl log`` (the module docstring says what it writes and how).

    ``out_dir`` is the run folder (its files are replaced only with ``force``), ``url`` the LCM
    bus, ``reserve_mb`` the free space [MiB] below which it stops; :meth:`run` records until the
    duration is over or it is stopped and returns the summary.

    ``receiver``: ``"c"`` the C receiver (:mod:`aeroctl.ops.logrx`: no Python call per
    message; udpm:// only, else a one-line :class:`UserError`), ``"lcm"`` lcm-python's
    subscription (every transport), ``"auto"`` (default) the C one when it can be used, else
    lcm-python's with a one-line notice on stderr saying why. Both write the same files (the
    event log's receive times are the kernel's with the C receiver, the dispatch time with
    lcm-python's).
    """

    def __init__(
        self,
        out_dir: str | Path,
        url: str | None = None,
        progress: bool = True,
        force: bool = False,
        reserve_mb: float = RESERVE_MB,
        receiver: str = "auto",
    ):
        if receiver not in RECEIVERS:
            raise UserError(f"--receiver {receiver}: want one of {', '.join(RECEIVERS)}")
        self.out = Path(out_dir)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {out_dir}: cannot create folder: {exc.strerror}") from None
        for name in ("lcm.log", "telemetry.rrd", "summary.json"):
            if (self.out / name).exists() and not force:
                raise UserError(f"{self.out / name} exists; pass --force to overwrite")
        self.reserve = int(reserve_mb * (1 << 20))
        free = self.free_bytes()
        if free < 2 * self.reserve:
            raise StorageError(
                f"--out {self.out}: only {free / (1 << 20):.1f} MiB free, need at least "
                f"{2 * self.reserve / (1 << 20):.0f} MiB (twice --reserve-mb) to start recording"
            )
        self.storage_error: str | None = None
        self._tlm_pending = 0  # telemetry frames in self.raw whose events are not yet on the file
        self._since_check = 0
        self.url = lcm_url(url)
        self.table = load_channels()
        self.tlm = BatchDecoder(self.table.get("AEROCTL_TELEMETRY").msg_class)
        self.status_cls = self.table.get("AEROCTL_STATUS").msg_class
        self.rx = None
        self.lc = None
        self.receiver_notice = None
        why = ""
        from ..rrd import RrdWriter, quiet_footer_notice

        quiet_footer_notice()  # before rerun's first import (the rrd has no footer)

        if receiver != "lcm":
            from .logrx import open_receiver

            import rerun  # noqa: F401  (its import takes a while: before the receiver collects)

            self.rx, why = open_receiver(
                with_recv_buffer(self.url, RECV_BUFFER_BYTES),
                "AEROCTL_",
                "AEROCTL_TELEMETRY",
                self.tlm.size,
                RX_BUFFER_BYTES,
                RX_IDLE_US,
            )
            if self.rx is None and receiver == "c":
                raise UserError(f"--receiver c: {why}")
        if self.rx is None:
            self.lc = open_lcm(with_recv_buffer(self.url, RECV_BUFFER_BYTES))
            if receiver == "auto":
                self.receiver_notice = f"log: receiving through lcm-python, not the C receiver: {why}"
                if self.url.startswith("udpm://"):  # where the C receiver would have run
                    sys.stderr.write(self.receiver_notice + "\n")
        self.rx_totals: dict = {}
        self.largest_take = 0  # the most events one take of the C receiver handed over
        self._fp_be = int.from_bytes(self.tlm.fingerprint, "big")
        self.events = self.rrd = None
        try:
            try:
                self.events = EventLogWriter(self.out / "lcm.log")
            except OSError as exc:
                raise StorageError(f"{self.out / 'lcm.log'}: cannot create: {exc.strerror}") from None
            # no chunk manifest at the end: rerun keeps it in memory for the whole recording (rrd.py)
            self.rrd = RrdWriter(self.out / "telemetry.rrd", recording_name=self.out.name, footer=False)
        except BaseException:
            self.close()  # the C receiver's thread and socket, the event log if it was opened
            raise
        self._closed = False
        self.progress = progress
        self.counts: Counter = Counter()
        # telemetry not yet logged, _n_raw rows: encoded messages (lcm-python's receiver), or
        # with the C receiver decoded records in the first _n_raw rows of one batch of
        # FLUSH_ROWS, logged as soon as it is full
        self.raw: list = []
        self._n_raw = 0
        self._batch = np.empty(FLUSH_ROWS if self.rx is not None else 0, dtype=self.tlm.dtype)
        self.ticks = TickTracker()
        self.dropped_first = self.dropped_last = None
        self.dropped_total = 0
        self.auth_first = self.auth_last = None
        self.last_status = None
        self.decode_errors = 0
        self._stop = False
        self._start = time.monotonic()
        self._next_flush = self._start + FLUSH_S
        self._next_progress = self._start + 1.0
        self._subs = []
        if self.lc is not None:
            sub = self.lc.subscribe("AEROCTL_.*", self._on)
            sub.set_queue_capacity(QUEUE_CAPACITY)
            self._subs.append(sub)

    def close(self) -> None:
        """Let go of what a logger that will not run holds: the C receiver (its thread and
        socket), the event log and the rrd file (both stay readable, with what they hold).
        :meth:`run` does this itself; closing twice, or after :meth:`run`, does nothing."""
        if getattr(self, "_closed", False):
            return
        self._closed = True
        if self.rx is not None:
            self.rx.close()
        close_lcm(self.lc, getattr(self, "_subs", ()))
        self.lc, self._subs = None, []
        for w in (self.rrd, self.events):
            if w is not None:
                try:
                    w.close()
                except Exception:  # noqa: BLE001  (closing after a failure: nothing more to keep)
                    pass
        self.rrd = self.events = None

    def __enter__(self) -> "TelemetryLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def free_bytes(self) -> int:
        try:
            return shutil.disk_usage(self.out).free
        except OSError:
            return 0

    def _storage_failed(self, what: str) -> None:
        if self.storage_error is None:
            self.storage_error = what
        self._stop = True

    def _check_space(self) -> None:
        free = self.free_bytes()
        if free < self.reserve:
            self._storage_failed(
                f"{self.out}: only {free / (1 << 20):.1f} MiB free (reserve {self.reserve / (1 << 20):.0f} MiB)"
            )

    def _on(self, channel: str, data: bytes) -> None:
        # Per message only what must be: the event log, a count and the size/fingerprint check;
        # telemetry is decoded a batch at a time in _flush (50k msg/s).
        if self.storage_error is not None:
            return
        try:
            self.events.write_event(time.time_ns() // 1000, channel, data)
        except OSError as exc:
            self._events_failed(exc)
            return
        if not self.events.buf:  # written through: every telemetry frame so far is on the file
            self._tlm_pending = 0
        # a flood can fill the disk between two batches: look every quarter reserve written
        self._since_check += len(data) + len(channel) + 24
        if self._since_check > self.reserve // 4:
            self._since_check = 0
            self._check_space()
            if self.storage_error is not None:
                return
        self.counts[channel] += 1
        if channel == "AEROCTL_TELEMETRY":
            if self.tlm.accept(data):
                self.raw.append(data)
                self._n_raw += 1
                if self.events.buf:
                    self._tlm_pending += 1
            else:
                self.decode_errors += 1
        elif channel == "AEROCTL_STATUS":
            try:
                self.last_status = self.status_cls.decode(data)
            except (ValueError, KeyError):
                self.decode_errors += 1

    def _events_failed(self, exc: OSError) -> None:
        """A write of the event log failed: it was cut back to its whole events; the telemetry
        whose events were lost with it does not go to the rrd either (the rrd holds a subset of
        the event log)."""
        self._storage_failed(f"{self.events.path}: write failed: {exc.strerror or exc}")
        if self._tlm_pending:
            self._drop_last_rows(self._tlm_pending)
        self._tlm_pending = 0

    def _drop_last_rows(self, k: int) -> None:
        """Forget the last ``k`` telemetry rows not yet logged."""
        self._n_raw -= k
        while k > 0 and self.rx is None:
            last = self.raw[-1]
            if isinstance(last, np.ndarray) and len(last) > k:
                self.raw[-1] = last[: len(last) - k]
                break
            self.raw.pop()
            k -= 1 if not isinstance(last, np.ndarray) else len(last)

    def _absorb(self, t) -> None:
        """One take of the C receiver (:class:`aeroctl.ops.logrx.Take`): its events to the event
        log as they are, its telemetry records (fingerprint checked, one frombuffer) to the
        pending batch, its other events counted one by one (status decoded)."""
        self.rx_totals = t.totals
        if self.storage_error is not None or t.n_events == 0:
            return
        try:
            self.events.write_events(t.log, t.n_events)
        except OSError as exc:
            self._events_failed(exc)
            return
        if not self.events.buf:
            self._tlm_pending = 0
        self._since_check += len(t.log)
        if self._since_check > self.reserve // 4:
            self._since_check = 0
            self._check_space()
        if t.tlm_events:
            self.counts["AEROCTL_TELEMETRY"] += t.tlm_events
            self.decode_errors += t.tlm_events - t.n_tlm  # of another size
        self.largest_take = max(self.largest_take, t.n_events)
        if t.n_tlm:
            size = self.tlm.size
            fp = np.ndarray((t.n_tlm,), dtype=">u8", buffer=t.tlm, strides=(size,))
            rec = np.frombuffer(t.tlm, dtype=self.tlm.dtype, count=t.n_tlm)
            ok = fp == self._fp_be
            if not ok.all():
                self.decode_errors += int(t.n_tlm - ok.sum())
                rec = rec[ok]
            # into the batch (the take's buffer is the receiver's again at the next take); a
            # full batch is logged at once
            i = 0
            while i < len(rec):
                k = min(len(rec) - i, FLUSH_ROWS - self._n_raw)
                self._batch[self._n_raw : self._n_raw + k] = rec[i : i + k]
                self._n_raw += k
                i += k
                if self.events.buf:
                    self._tlm_pending += k
                if self._n_raw == FLUSH_ROWS:
                    self._flush()
        log = t.log
        for off in t.other.tolist():
            chlen = int.from_bytes(log[off + 20 : off + 24], "big")
            dlen = int.from_bytes(log[off + 24 : off + 28], "big")
            channel = bytes(log[off + 28 : off + 28 + chlen]).decode("utf-8", "replace")
            self.counts[channel] += 1
            if channel == "AEROCTL_STATUS":
                try:
                    self.last_status = self.status_cls.decode(bytes(log[off + 28 + chlen : off + 28 + chlen + dlen]))
                except (ValueError, KeyError):
                    self.decode_errors += 1

    def _flush(self) -> None:
        # also after a reserve stop: the reserve is the room for these last events
        if not self.events.failed:
            try:
                self.events.flush()
                self._tlm_pending = 0
            except OSError as exc:
                self._events_failed(exc)
        if self.storage_error is None:
            self._check_space()
        if self.rx is not None:
            if self._n_raw:
                n, self._n_raw = self._n_raw, 0
                self._log_batch(self._batch[:n])  # its columns are copies: the batch is free again
            return
        if not self.raw:
            return
        rec = self.tlm.decode(self.raw)
        self.raw, self._n_raw = [], 0
        self._log_batch(rec)

    def _log_batch(self, rec: np.ndarray) -> None:
        restarts = self.ticks.add_many(rec["tick"])
        dropped = rec["frames_dropped_count"].astype(np.int64)
        auth = rec["auth_failure_count"].astype(np.int64)
        # Dropped-frame counters are cumulative since boot: a firmware restart starts them again.
        start = 0
        for r in list(restarts) + [len(rec)]:
            if r > start:
                if self.dropped_first is None:
                    self.dropped_first, self.auth_first = int(dropped[start]), int(auth[start])
                self.dropped_last, self.auth_last = int(dropped[r - 1]), int(auth[r - 1])
            if r < len(rec):  # the restart at r: bank what the previous boot dropped
                self.dropped_total += self.dropped_last - self.dropped_first
                self.dropped_first = 0
            start = r
        # the batch goes to the rrd even when stopping for the reserve: that room is for it
        hz = self.last_status.tick_rate_hz if self.last_status is not None else None
        try:
            self.rrd.wait_written()  # the previous batch: at most one in rerun's queue
            self.rrd.write_columns(telemetry_columns(rec, hz if hz and hz > 0 else None))
        except Exception as exc:  # rerun's errors are not OSError  # noqa: BLE001
            self._storage_failed(f"{self.rrd.path}: write failed: {exc}")

    def request_stop(self, *_):
        self._stop = True

    def _drain(self, max_s: float | None = None) -> None:
        """On stop, handle what already reached this machine (LCM's queue, the socket buffer)
        before closing, for at most ``max_s`` (default ``DRAIN_S``): a flood's tail is logged,
        not dropped, in batches of at most ``FLUSH_ROWS`` as while running."""
        t_end = time.monotonic() + (DRAIN_S if max_s is None else max_s)
        if self.rx is not None:
            self.rx.stop()  # it reads the socket empty, then says done
            while time.monotonic() < t_end and self.storage_error is None:
                t = self.rx.take(20)
                self._absorb(t)
                if self._n_raw >= FLUSH_ROWS:
                    self._flush()
                if t.done and t.n_events == 0:
                    break
            return
        pump = LcmPump(self.lc)
        while time.monotonic() < t_end and self.storage_error is None:
            try:
                n = pump.handle_many(20, HANDLE_BURST)
            except UserError:  # the bus keeps failing: close with what was handled
                break
            if n == 0:
                break
            if self._n_raw >= FLUSH_ROWS:
                self._flush()

    def _service(self, now: float) -> None:
        """The receive loop's bookkeeping between bursts of messages: a batch to the rrd when
        ``FLUSH_S`` have passed or ``FLUSH_ROWS`` rows are buffered, the progress line."""
        if now >= self._next_flush or self._n_raw >= FLUSH_ROWS:
            self._flush()
            self._next_flush = now + FLUSH_S
        if self.progress and now >= self._next_progress:
            tty = sys.stderr.isatty()
            self._next_progress = now + (1.0 if tty else 5.0)
            line = (
                f"log: {now - self._start:6.1f} s, {sum(self.counts.values())} messages, "
                f"{self.ticks.frames + self._n_raw} telemetry, tick {'-' if self.ticks.last is None else self.ticks.last}"
            )
            sys.stderr.write(("\r" + line) if tty else line + "\n")
            sys.stderr.flush()

    def run(self, duration_s: float | None = None) -> dict:
        if self._closed:
            raise RuntimeError("TelemetryLogger.run: the logger was closed (or has run); make a new one")
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        start = self._start = time.monotonic()
        self._next_flush = start + FLUSH_S
        self._next_progress = start + 1.0
        tty = sys.stderr.isatty()
        pump = LcmPump(self.lc) if self.lc is not None else None
        try:
            while not self._stop and self.rx is not None:
                t = self.rx.take(TAKE_WAIT_MS)
                self._absorb(t)
                if t.done:  # the receive thread failed (a socket error)
                    self._storage_failed(f"LCM bus {self.url}: receive failed: {os.strerror(t.error)}")
                    break
                if t.n_events:
                    time.sleep(TAKE_IDLE_S)  # let a batch collect: Python's work is per take
                now = time.monotonic()
                self._service(now)
                if duration_s is not None and now - start >= duration_s:
                    break
            while not self._stop and pump is not None:
                n = pump.handle_many(50, HANDLE_BURST)
                if n < 0:  # EINTR: the signal handler runs right after this
                    continue
                if 0 < n < HANDLE_BURST:
                    # the queue is empty: let messages collect for a moment instead of waking
                    # up (two context switches) for every one of them
                    time.sleep(IDLE_S)
                now = time.monotonic()
                self._service(now)
                if duration_s is not None and now - start >= duration_s:
                    break
            if self.storage_error is None:
                self._drain()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self._flush()
            if self.rx is not None:
                self.rx.close()
            close_lcm(self.lc, self._subs)
            self.lc, self._subs = None, []
            try:
                self.rrd.close()
            except Exception as exc:  # noqa: BLE001
                self._storage_failed(f"{self.rrd.path}: close failed: {exc}")
            try:
                self.events.close()  # after a reserve stop this writes the last events: the reserve is room for them
            except OSError as exc:
                self._storage_failed(f"{self.events.path}: write failed: {exc.strerror or exc}")
            if self.progress and tty:
                sys.stderr.write("\n")
            self._closed = True
        try:
            summary = self.write_summary(time.monotonic() - start)
        except OSError as exc:
            self._storage_failed(f"{self.out / 'summary.json'}: write failed: {exc.strerror}")
            summary = None
        if self.storage_error is not None:
            last = "-" if self.ticks.last is None else self.ticks.last
            raise StorageError(
                f"stopped recording: {self.storage_error}; {self.ticks.frames} telemetry "
                f"frames up to tick {last} are in {self.out} (lcm.log and telemetry.rrd readable)"
            )
        return summary

    def receiver_summary(self) -> dict:
        """Which receiver recorded and, for the C one, what it lost: messages dropped because
        its buffer was full, datagrams the kernel dropped on its socket (its receive buffer
        full), datagrams that were no LCM message (or a fragment that did not fit), fragmented
        messages too big to reassemble. lcm-python's receiver does not say what it drops."""
        if self.rx is None:
            return {"path": "lcm-python", "notice": self.receiver_notice}
        t = self.rx_totals
        return {
            "path": "c",
            "datagrams": t.get("datagrams", 0),
            "dropped_buffer_full": t.get("dropped_full", 0),
            "dropped_by_socket": t.get("dropped_socket", 0),
            "malformed_datagrams": t.get("malformed", 0),
            "too_big": t.get("too_big", 0),
            "largest_take": self.largest_take,
        }

    def write_summary(self, duration_s: float) -> dict:
        gaps = self.ticks.summary()
        dropped = self.dropped_total + (
            (self.dropped_last - self.dropped_first) if self.dropped_first is not None else 0
        )
        s = {
            "duration_s": round(duration_s, 3),
            "messages": dict(sorted(self.counts.items())),
            "telemetry": gaps,
            "first_tick": self.ticks.first,
            "last_tick": self.ticks.last,
            "firmware_rx_frames_dropped": dropped,
            "firmware_auth_failures": (self.auth_last - self.auth_first) if self.auth_first is not None else 0,
            "decode_errors": self.decode_errors,
            "storage_error": self.storage_error,
            "files": {"lcm_log": "lcm.log", "rrd": "telemetry.rrd"},
            "receiver": self.receiver_summary(),
        }
        if self.last_status is not None:
            s["gain_set_name"] = unpack_name(self.last_status.gain_set_name)
            s["gain_set_hash"] = bytes(self.last_status.gain_set_hash).hex()
        (self.out / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        return s
