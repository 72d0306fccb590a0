"""`aeroctl log` ingest rate: publish telemetry straight on a private LCM bus
at a paced rate while `aeroctl log` records it, then read the logger's summary.

A run at rate R publishes N = R x seconds telemetry messages with ticks 1..N from a small C
publisher (bench/lcm_flood.c, ~2 us of CPU per message where Python spends ~10), paced on the
wall clock; it is lossless when the logger's summary has exactly N
frames, ticks 1..N, no gap. The rates go up until one is lost or the publisher cannot keep up
(achieved < 98 % of offered), so the flood can go past the target. Then one long flood at the
target rate (``long_factor`` times as long: 600,000 messages in `make bench`, 13x what one
buffer of the C receiver holds and 9x lcm-python's queue, so neither they nor the socket
buffer can hide a logger slower than the rate) is the judged one.

The logger's memory is its anonymous resident set (RssAnon) sampled every 0.2 s. "Flat" is
judged on the long flood: its growth stays under the bound that follows from the logger's
configuration (``aeroctl.ops.logger.memory_bound_bytes`` of the receiver it used: the C
receiver's buffers or a full LCM queue, and two batches), which does not change with the
flood's length; memory that grew by more than ~100 B a message would break it in 600,000
messages. The second half's growth over the first is reported too; it includes the receiver's
backlog when the logger is behind, so it is not judged alone (the test without a queue,
tests/groundstation/ops/test_logger_memory.py, judges it).

The logger's CPU per message (all its threads, /proc utime + stime) is judged against 5 us
(the median over the lossless floods at the target rate: the ladder's, the long one, the one
under load; at lower rates its fixed costs, a wake-up every millisecond and every take, weigh
more per message: ~10 us at 10k msg/s), and the same 3 s flood at the target rate through
lcm-python's receiver (``aeroctl log --receiver lcm``, what the logger used before the C
receiver) is reported beside it: a ratio in the same run, as CPU time moves by 1.7x between
runs a minute apart on this shared VM.

A logger cheap enough keeps up on a busy machine: the long flood runs once more beside
``competitors`` CPU-bound processes (``while 1: pass`` at the logger's priority, started with
the flood, stopped after it), and must be lossless there too. The load it ran under is stated
as the mean of the kernel's runnable tasks (``procs_running`` of /proc/stat, sampled every
0.2 s during the flood) and the 1-minute load average at its end. The publisher runs at nice
-5 where it may (it has to keep offering the rate against the same competition).

The bus is a private multicast port (7692, ttl=0): nothing leaves this machine and nobody
else's tools see the flood.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "groundstation"))
PY = REPO / ".venv" / "bin" / "python"
OPS = [str(PY), "-m", "aeroctl.ops.cli"]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bridge_flood import _wait_for as _wait_line, judge_logger_summary, start_logger  # noqa: E402  (shared by both floods)

URL = "udpm://239.255.76.67:7692?ttl=0"


def _rss_anon_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("RssAnon:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _cpu_s(pid: int) -> float | None:
    """utime + stime of a process (all its threads) from /proc/PID/stat."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


FLOOD = REPO / "build" / "bench" / "lcm_flood"
# The publisher runs at nice -5 when it may (root): on a busy machine it then keeps offering the
# rate (it competes with the load for CPU like the logger, and a publisher that falls behind
# makes the flood unjudged); the logger keeps the default priority.
PUBLISHER_NICE = -5


def _publisher_priority() -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, 0, PUBLISHER_NICE)
    except OSError:
        pass


def _procs_running() -> int | None:
    """Tasks the kernel has runnable now (/proc/stat procs_running, this one included)."""
    try:
        for line in Path("/proc/stat").read_text().splitlines():
            if line.startswith("procs_running"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


SPINNER = [sys.executable, "-c", "while 1: pass"]


def flood_once(tmp: Path, rate_hz: float, seconds: float, competitors: int = 0, receiver: str = "auto") -> dict:
    """One flood of ``rate_hz`` for ``seconds`` into ``aeroctl log --receiver receiver``,
    beside ``competitors`` CPU-bound processes."""
    from aeroctl.link import new_message

    n = int(rate_hz * seconds)
    t = new_message("telemetry_t")
    t.n_states, t.y_plunge_m = 12, 1e-3
    template = t.encode()  # lcm_flood sets tick and time_us of message k to k, 1000 k
    out = tmp / f"logflood{int(rate_hz)}"
    log = start_logger(out, URL, ("--receiver", receiver))
    res = {"offered_hz": rate_hz, "sent": n, "receiver": receiver, "competitors": competitors}
    rss = []  # (seconds since the flood started, RssAnon KiB)
    running = []  # runnable tasks, sampled with the memory
    spin = []

    def sample(t0: float) -> None:
        rss.append((time.monotonic() - t0, _rss_anon_kib(log.pid)))
        r = _procs_running()
        if r is not None and pub.poll() is None:
            running.append(r)

    try:
        if not _wait_line(log, "log:", 180.0):
            res["error"] = "logger did not start"
            return res
        spin = [subprocess.Popen(SPINNER) for _ in range(competitors)]
        t_start = time.monotonic()
        cpu0 = _cpu_s(log.pid)
        pub = subprocess.Popen(
            [str(FLOOD), URL, "AEROCTL_TELEMETRY", repr(rate_hz), str(n)],
            preexec_fn=_publisher_priority,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        pub.stdin.write(template)
        pub.stdin.close()
        sample(t_start)
        while pub.poll() is None:
            sample(t_start)
            time.sleep(0.2)
        outp = pub.stdout.read().decode()
        pub.stdout.close()
        pub.stderr.close()
        took = float(outp.split(" in ")[1].split()[0]) if " in " in outp else float("inf")
        res["achieved_hz"] = n / took
        if competitors:
            res["load_avg_1min_at_end"] = os.getloadavg()[0]
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:  # the logger catches up; memory still sampled
            sample(t_start)
            time.sleep(0.2)
        cpu1 = _cpu_s(log.pid)
        if cpu0 is not None and cpu1 is not None:
            res["logger_cpu_s"] = cpu1 - cpu0
        if running:
            res["runnable_tasks_mean"] = statistics.fmean(running)
    finally:
        for p in spin:
            p.kill()
            p.wait()
        log.send_signal(signal.SIGTERM)  # it drains what is queued, then writes its summary
        try:
            log.wait(timeout=120)
        except subprocess.TimeoutExpired:
            log.kill()
            log.wait()
        log.stderr.close()
    if not judge_logger_summary(out, n, rate_hz, res):
        return res
    try:
        res["logger_receiver"] = json.loads((out / "summary.json").read_text()).get("receiver")
    except (OSError, ValueError):
        pass
    if res.get("logger_cpu_s") and res["received"]:
        # CPU the logger spent per message received: its rate on one free core, whatever the load
        res["logger_cpu_us_per_msg"] = 1e6 * res["logger_cpu_s"] / res["received"]
        res["logger_capacity_msgs_per_cpu_s"] = res["received"] / res["logger_cpu_s"]
    r = [(t, x) for t, x in rss if x is not None]
    if r:
        base = r[0][1]
        res["rss_anon_kib_start"], res["rss_anon_kib_max"] = base, max(x for _, x in r)
        res["rss_anon_growth_kib"] = res["rss_anon_kib_max"] - base
        half = 0.5 * n / rate_hz  # the first half of the flood, by its offered duration
        first = [x - base for t, x in r if t <= half]
        later = [x - base for t, x in r if t > half]
        if first and later:
            res["rss_anon_growth_first_half_kib"] = max(first)
            res["rss_anon_growth_second_half_kib"] = max(later)
    return res


def judge_memory(run: dict, bound_kib: float) -> dict:
    """Flat memory in one flood: its RssAnon growth under ``bound_kib``, the logger's own bound,
    which no flood length changes. The growth of its second half over the most its first half
    took is reported: it holds the LCM queue's backlog (a logger behind the flood, lossless or
    not, fills its queue: ~400 B a message), so it is not judged alone."""
    g = run.get("rss_anon_growth_kib")
    a, b = run.get("rss_anon_growth_first_half_kib"), run.get("rss_anon_growth_second_half_kib")
    out = {"bound_kib": bound_kib, "growth_kib": g}
    if g is None:
        out["flat"] = None
        return out
    if a is not None and b is not None:
        out["second_half_minus_first_kib"] = b - a
    out["flat"] = bool(g <= bound_kib)
    out["per_message_leak_to_break_bound_b"] = 1024 * bound_kib / max(1, run.get("sent", 1))
    return out


def ingest_rate(
    tmp: Path,
    rates=(10_000, 25_000, 50_000, 75_000, 100_000),
    seconds: float = 3.0,
    target_hz: float = 50_000,
    long_factor: float = 4.0,
    competitors: int = 2,
    cpu_target_us: float = 5.0,
) -> dict:
    """Run the rates in increasing order until one loses a message. ``sustained_lossless_hz``
    is the highest lossless rate the publisher really offered (kept up). Then a flood at
    ``target_hz`` ``long_factor`` times as long: lossless in it and flat memory (module
    docstring) are the judged figures."""
    from aeroctl.ops import logger as lg

    runs, best = [], 0.0
    for r in rates:
        res = flood_once(tmp, float(r), seconds)
        runs.append(res)
        if not res.get("lossless"):
            break
        if res.get("kept_up"):
            best = float(r)
    long_run = flood_once(tmp, float(target_hz), seconds * long_factor)
    loaded = flood_once(tmp, float(target_hz), seconds * long_factor, competitors=competitors)
    lcm_ref = flood_once(tmp, float(target_hz), seconds, receiver="lcm")
    path = (long_run.get("logger_receiver") or {}).get("path", "c")
    bound_kib = lg.memory_bound_bytes(receiver="c" if path == "c" else "lcm") / 1024
    lossless_runs = [r for r in runs + [long_run, loaded] if r.get("lossless") and "logger_cpu_us_per_msg" in r]
    at_target = [r for r in lossless_runs if r["offered_hz"] == target_hz]  # the judged figure
    us = statistics.median(r["logger_cpu_us_per_msg"] for r in at_target) if at_target else None
    all_us = [r["logger_cpu_us_per_msg"] for r in lossless_runs]
    ref_us = lcm_ref.get("logger_cpu_us_per_msg")
    return {
        "runs": runs,
        "sustained_lossless_hz": best,
        "target_hz": target_hz,
        "long_flood": long_run,
        "long_flood_lossless": bool(long_run.get("lossless") and long_run.get("kept_up")),
        "loaded_flood": loaded,
        "loaded_flood_lossless": bool(loaded.get("lossless") and loaded.get("kept_up")),
        "receiver": path,
        "lcm_python_flood": lcm_ref,
        "lcm_python_cpu_us_per_msg": ref_us,
        "cpu_target_us_per_msg": cpu_target_us,
        "lcm_python_over_logger_cpu": ref_us / us if ref_us and us else None,
        "memory": judge_memory(long_run, bound_kib),
        "logger_config": {
            "queue_capacity": lg.QUEUE_CAPACITY,
            "flush_rows": lg.FLUSH_ROWS,
            "memory_bound_mib": bound_kib / 1024,
            "rx_buffer_bytes": lg.RX_BUFFER_BYTES,
        },
        "logger_cpu_us_per_msg_median": us,
        "logger_cpu_us_per_msg_floods_at_target": len(at_target),
        "logger_cpu_us_per_msg_range_all_rates": [min(all_us), max(all_us)] if all_us else None,
        "logger_msgs_per_cpu_s_median": 1e6 / us if us else None,
        "ratio_over_target": best / target_hz,
        "seconds_per_run": seconds,
        "lcm_url": URL,
        "load_avg": os.getloadavg(),
        "how": "telemetry_t published on a private LCM bus from one process, aeroctl log "
        "recording; loss from the logger's summary, memory from /proc RssAnon, CPU from /proc stat",
    }


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        print(json.dumps(ingest_rate(Path(td)), indent=2))
