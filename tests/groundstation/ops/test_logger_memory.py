"""The logger's memory is bounded by its configuration, not by how many messages it records:
batches of at most FLUSH_ROWS (+ one burst), at most one batch in rerun's file-sink queue, and
200,000 messages whose second half adds nothing that grows with them. Every file it writes reads
back with every message. No timing: messages go through an in-process bus (memq://)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aeroctl.link import new_message
from aeroctl.ops import logger as lg
from aeroctl.ops import logrx
from aeroctl.rrd import read_rrd_scalars

HERE = Path(__file__).resolve().parent


def _telemetry(k: int) -> bytes:
    t = new_message("telemetry_t")
    t.tick, t.time_us, t.n_states = k, 1000 * k, 12
    return t.encode()


def _lcm_log_count(path: Path) -> int:
    import lcm

    return sum(1 for _ in lcm.EventLog(str(path), "r"))


def test_batches_are_bounded_and_rerun_holds_one_at_a_time(tmp_path, monkeypatch):
    n = 2 * lg.FLUSH_ROWS + lg.FLUSH_ROWS // 2
    monkeypatch.setattr(lg, "DRAIN_S", 600.0)  # the test's bound is the message count, not time
    L = lg.TelemetryLogger(tmp_path / "run", "memq://", progress=False)
    calls = []
    write, wait = L.rrd.write_columns, L.rrd.wait_written
    monkeypatch.setattr(L.rrd, "write_columns", lambda cols, **kw: (calls.append(len(cols["tick"])), write(cols, **kw)))
    monkeypatch.setattr(L.rrd, "wait_written", lambda: (calls.append("wait"), wait()))
    for k in range(1, n + 1):
        L.lc.publish("AEROCTL_TELEMETRY", _telemetry(k))
    L.request_stop()  # what is queued is drained on stop, in batches
    s = L.run()
    batches = [c for c in calls if c != "wait"]
    assert sum(batches) == n and len(batches) >= 3
    assert max(batches) <= lg.FLUSH_ROWS + lg.HANDLE_BURST
    for i, c in enumerate(calls):  # every batch waits for the one before it to be written
        if c != "wait":
            assert i > 0 and calls[i - 1] == "wait"
    assert s["telemetry"]["frames"] == n and s["telemetry"]["gaps"] == 0
    t, v = read_rrd_scalars(tmp_path / "run" / "telemetry.rrd")["link/tick"]
    np.testing.assert_array_equal(v, np.arange(1, n + 1))
    assert _lcm_log_count(tmp_path / "run" / "lcm.log") == n


@pytest.mark.slow
def test_memory_does_not_grow_with_the_recording(tmp_path):
    """RssAnon growth of the recorder over 200,000 messages (10 batches): under the bound
    (``lg.memory_bound_bytes`` without the LCM queue, which memq does not use, and 60 MiB
    less a full queue), and the second
    100,000 messages add no more than 8 MiB to the most the first took (the allocator's
    slack)."""
    n = 200_000
    out = tmp_path / "run"
    p = subprocess.run(
        [sys.executable, str(HERE / "logger_memory_driver.py"), str(out), str(n)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    growth = np.array([g for _, g in r["samples"]], dtype=float) * 1024  # bytes
    ks = np.array([k for k, _ in r["samples"]])
    # the bound of this configuration, within 60 MiB for the whole logger
    # (of which a full LCM queue may take its share)
    bound = min(lg.memory_bound_bytes(queue=0), 60 * 2**20 - lg.QUEUE_CAPACITY * lg.QUEUE_BYTES_PER_MSG)
    assert growth.max() <= bound, f"grew {growth.max() / 2**20:.1f} MiB, bound {bound / 2**20:.1f} MiB"
    first, second = growth[ks <= n // 2].max(), growth[ks > n // 2].max()
    assert second - first <= 8 * 2**20, f"first half {first / 2**20:.1f} MiB, second {second / 2**20:.1f} MiB"
    s = json.loads((out / "summary.json").read_text())
    assert s["telemetry"]["frames"] == n and s["first_tick"] == 1 and s["last_tick"] == n
    assert _lcm_log_count(out / "lcm.log") == n


@pytest.mark.slow
@pytest.mark.skipif(not logrx.LIB_PATH.exists(), reason="build/host/liblogrx.so not built (make logrx)")
def test_memory_does_not_grow_with_the_recording_through_the_c_receiver(tmp_path):
    """The same 200,000 messages through the C receiver (a loopback udpm bus, each burst taken
    before the next): growth under ``lg.memory_bound_bytes(receiver="c")`` and the second half
    no more than 8 MiB over the first."""
    n = 200_000
    out = tmp_path / "run"
    p = subprocess.run(
        [sys.executable, str(HERE / "logger_memory_driver.py"), str(out), str(n), "c"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout.strip().splitlines()[-1])
    growth = np.array([g for _, g in r["samples"]], dtype=float) * 1024
    ks = np.array([k for k, _ in r["samples"]])
    bound = lg.memory_bound_bytes(receiver="c")
    assert growth.max() <= bound, f"grew {growth.max() / 2**20:.1f} MiB, bound {bound / 2**20:.1f} MiB"
    first, second = growth[ks <= n // 2].max(), growth[ks > n // 2].max()
    assert second - first <= 8 * 2**20, f"first half {first / 2**20:.1f} MiB, second {second / 2**20:.1f} MiB"
    s = json.loads((out / "summary.json").read_text())
    assert s["telemetry"]["frames"] == n and s["first_tick"] == 1 and s["last_tick"] == n
    assert s["receiver"]["path"] == "c" and s["receiver"]["dropped_by_socket"] == 0
    assert _lcm_log_count(out / "lcm.log") == n


def _rss_anon_kib() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssAnon:"))


def test_the_recording_does_not_grow_with_the_number_of_batches(tmp_path):
    """An hour of 100 Hz telemetry is 1,800 rrd batches of ~11 entities. rerun's file sink keeps
    a manifest entry per chunk in memory until the file is closed when it ends the file with a
    footer (~0.3 KiB each: 7 MiB in the one-hour link soak), so the logger writes none: 700
    batches after 100 to warm up add under 1 MiB to the heap (2.7 MiB with a footer). The file
    is a whole recording without the manifest, every row readable."""
    import rerun_bindings

    L = lg.TelemetryLogger(tmp_path / "run", "memq://", progress=False)
    rows = 20
    rec = np.zeros(rows, dtype=L.tlm.dtype)
    before = None
    for b in range(800):
        if b == 100:
            before = _rss_anon_kib()
        rec["tick"] = np.arange(b * rows, (b + 1) * rows) + 1
        L.rrd.wait_written()
        L.rrd.write_columns(lg.telemetry_columns(rec))
    growth = _rss_anon_kib() - before
    L.close()
    assert growth < 1024, f"the heap grew {growth} KiB over 700 batches"
    path = tmp_path / "run" / "telemetry.rrd"
    assert not rerun_bindings.check_for_rrd_footer(str(path))
    _, v = read_rrd_scalars(path)["link/tick"]
    np.testing.assert_array_equal(v, np.arange(1, 800 * rows + 1))
