"""``aeroctl log``: record the bus to a run folder.

``RUN/lcm.log``       every AEROCTL_* event (``lcm-logplayer`` replays it)
``RUN/telemetry.rrd`` telemetry in batched rerun columns (entities of :data:`aeroctl.rrd.ENTITIES`)
``RUN/summary.json``  duration, messages per channel, tick gaps, firmware restarts, dropped frames

Rows are buffered for at most ``FLUSH_S`` (or ``FLUSH_ROWS`` rows) and then sent as one column
batch, so the logger keeps up with the full tick rate; the event log is written as events
arrive. Stopping (Ctrl-C, SIGTERM, ``duration``) flushes both, so nothing received is lost; a
SIGKILL loses at most the last ``FLUSH_S`` of the rrd (the event log has them).

Memory: rerun keeps a few hundred bytes per chunk written (one chunk per entity per batch)
until the recording is closed, so the logger's memory grows with the number of batches, not
with the rows: 2 s batches keep it to a few MB per hour of logging (measured by ``make soak``,
RELIABILITY.md); 0.25 s batches grew it by ~60 MB per hour.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..link import load_channels, unpack_name
from .bus import LcmPump, lcm_url, open_lcm

FLUSH_S = 2.0
FLUSH_ROWS = 4000
TLM_FIELDS = ("tick", "time_us", "y_plunge_m", "y_pitch_rad", "flap_cmd_rad", "flap_applied_rad",
              "servo_pulse_us", "safety_state", "error_bits", "trip_reason", "frames_dropped_count",
              "crc_error_count", "tick_overrun_count", "auth_failure_count")
N_XHAT = 16


def telemetry_row(m) -> tuple:
    return tuple(getattr(m, f) for f in TLM_FIELDS) + tuple(m.xhat) + (m.n_states,)


def telemetry_columns(rows: list[tuple]) -> dict[str, np.ndarray]:
    """Rows of :func:`telemetry_row` -> named columns in the run-file/rrd vocabulary."""
    a = np.array(rows, dtype=float).reshape(len(rows), len(TLM_FIELDS) + N_XHAT + 1)
    c = {f: a[:, i] for i, f in enumerate(TLM_FIELDS)}
    cols = {
        "tick": c["tick"].astype(np.int64), "t_s": c["time_us"] / 1e6,
        "y_h_m": c["y_plunge_m"], "y_alpha_rad": c["y_pitch_rad"],
        "flap_cmd_rad": c["flap_cmd_rad"], "flap_applied_rad": c["flap_applied_rad"],
        "servo_pulse_us": c["servo_pulse_us"], "safety_state": c["safety_state"],
        "trip_reason": c["trip_reason"], "error_bits": c["error_bits"],
        "frames_dropped_count": c["frames_dropped_count"], "crc_error_count": c["crc_error_count"],
        "tick_overrun_count": c["tick_overrun_count"], "auth_failure_count": c["auth_failure_count"],
    }
    for i in range(N_XHAT):
        cols[f"xhat_{i}"] = a[:, len(TLM_FIELDS) + i]
    return cols


def _gaps_from_steps(steps: Counter, n_frames: int, restarts: int, decimation: int | None) -> dict:
    pos = {d: n for d, n in steps.items() if d > 0}
    if decimation is None:
        # the most common step; ties go to the smaller one (as np.bincount(...).argmax())
        decimation = min(pos, key=lambda d: (-pos[d], d)) if pos else 0
    gaps = {d: n for d, n in pos.items() if decimation and d > decimation}
    return {
        "frames": int(n_frames), "decimation_ticks": int(decimation),
        "gaps": int(sum(gaps.values())),
        "missing_frames": int(sum((d // decimation - 1) * n for d, n in gaps.items())) if decimation else 0,
        "irregular_steps": int(sum(n for d, n in pos.items() if d % decimation)) if decimation else 0,
        "restarts": int(restarts),
    }


def tick_gaps(ticks, decimation: int | None = None) -> dict:
    """Continuity of a telemetry tick sequence.

    ``decimation`` (ticks between frames) defaults to the most common step. A step larger
    than it is a gap (``missing`` frames = step/decimation - 1 summed); a step <= 0 is a
    firmware restart (the tick counter starts again).
    """
    t = np.asarray(ticks, dtype=np.int64)
    d = np.diff(t)
    vals, counts = np.unique(d[d > 0], return_counts=True)
    return _gaps_from_steps(Counter(dict(zip(vals.tolist(), counts.tolist()))), len(t),
                            int(np.count_nonzero(d <= 0)), decimation)


class TickTracker:
    """:func:`tick_gaps` of a sequence fed one tick at a time, in memory that does not grow with
    its length (a histogram of the steps between frames, which has a handful of entries)."""

    def __init__(self):
        self.steps: Counter = Counter()
        self.frames = 0
        self.restarts = 0
        self.first = self.last = None

    def add(self, tick: int) -> bool:
        """Count ``tick``; True when it restarts the sequence (not after the previous one)."""
        restart = self.last is not None and tick <= self.last
        if restart:
            self.restarts += 1
        elif self.last is not None:
            self.steps[tick - self.last] += 1
        if self.first is None:
            self.first = tick
        self.last = tick
        self.frames += 1
        return restart

    def summary(self, decimation: int | None = None) -> dict:
        return _gaps_from_steps(self.steps, self.frames, self.restarts, decimation)


class TelemetryLogger:
    def __init__(self, out_dir: str | Path, url: str | None = None, progress: bool = True,
                 force: bool = False):
        import lcm

        self.out = Path(out_dir)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {out_dir}: cannot create folder: {exc.strerror}") from None
        for name in ("lcm.log", "telemetry.rrd", "summary.json"):
            if (self.out / name).exists() and not force:
                raise UserError(f"{self.out / name} exists; pass --force to overwrite")
        self.url = lcm_url(url)
        self.table = load_channels()
        self.tlm_cls = self.table.get("AEROCTL_TELEMETRY").msg_class
        self.status_cls = self.table.get("AEROCTL_STATUS").msg_class
        self.lc = open_lcm(self.url)
        self.events = lcm.EventLog(str(self.out / "lcm.log"), "w", overwrite=True)
        from ..rrd import RrdWriter

        self.rrd = RrdWriter(self.out / "telemetry.rrd", recording_name=self.out.name)
        self.progress = progress
        self.counts: Counter = Counter()
        self.rows: list[tuple] = []
        self.ticks = TickTracker()
        self.dropped_first = self.dropped_last = None
        self.dropped_total = 0
        self.auth_first = self.auth_last = None
        self.last_status = None
        self.decode_errors = 0
        self._stop = False
        self.lc.subscribe("AEROCTL_.*", self._on)

    def _on(self, channel: str, data: bytes) -> None:
        self.events.write_event(time.time_ns() // 1000, channel, data)
        self.counts[channel] += 1
        try:
            if channel == "AEROCTL_TELEMETRY":
                m = self.tlm_cls.decode(data)
                if self.ticks.add(m.tick):  # firmware restarted: counters too
                    self.dropped_total += self.dropped_last - self.dropped_first
                    self.dropped_first = 0
                self.rows.append(telemetry_row(m))
                if self.dropped_first is None:
                    self.dropped_first = m.frames_dropped_count
                    self.auth_first = m.auth_failure_count
                self.dropped_last = m.frames_dropped_count
                self.auth_last = m.auth_failure_count
            elif channel == "AEROCTL_STATUS":
                self.last_status = self.status_cls.decode(data)
        except (ValueError, KeyError):
            self.decode_errors += 1

    def _flush(self) -> None:
        if self.rows:
            self.rrd.write_columns(telemetry_columns(self.rows))
            self.rows = []

    def request_stop(self, *_):
        self._stop = True

    def run(self, duration_s: float | None = None) -> dict:
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        start = time.monotonic()
        next_flush = start + FLUSH_S
        next_progress = start + 1.0
        tty = sys.stderr.isatty()
        pump = LcmPump(self.lc)
        try:
            while not self._stop:
                if not pump.handle(50):  # EINTR: the signal handler runs right after this
                    continue
                now = time.monotonic()
                if now >= next_flush or len(self.rows) >= FLUSH_ROWS:
                    self._flush()
                    next_flush = now + FLUSH_S
                if self.progress and now >= next_progress:
                    next_progress = now + (1.0 if tty else 5.0)
                    line = (f"log: {now - start:6.1f} s, {sum(self.counts.values())} messages, "
                            f"{self.ticks.frames} telemetry, tick {'-' if self.ticks.last is None else self.ticks.last}")
                    sys.stderr.write(("\r" + line) if tty else line + "\n")
                    sys.stderr.flush()
                if duration_s is not None and now - start >= duration_s:
                    break
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            self._flush()
            self.rrd.close()
            self.events.close()
            if self.progress and tty:
                sys.stderr.write("\n")
        return self.write_summary(time.monotonic() - start)

    def write_summary(self, duration_s: float) -> dict:
        gaps = self.ticks.summary()
        dropped = self.dropped_total + ((self.dropped_last - self.dropped_first)
                                        if self.dropped_first is not None else 0)
        s = {
            "duration_s": round(duration_s, 3),
            "messages": dict(sorted(self.counts.items())),
            "telemetry": gaps,
            "first_tick": self.ticks.first,
            "last_tick": self.ticks.last,
            "firmware_rx_frames_dropped": dropped,
            "firmware_auth_failures": (self.auth_last - self.auth_first) if self.auth_first is not None else 0,
            "decode_errors": self.decode_errors,
            "files": {"lcm_log": "lcm.log", "rrd": "telemetry.rrd"},
        }
        if self.last_status is not None:
            s["gain_set_name"] = unpack_name(self.last_status.gain_set_name)
            s["gain_set_hash"] = bytes(self.last_status.gain_set_hash).hex()
        (self.out / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        return s
