"""`aeroctl log` ingest rate: publish telemetry straight on a private LCM bus
at a paced rate while `aeroctl log` records it, then read the logger's summary.

A run at rate R publishes N = R x seconds telemetry messages with ticks 1..N from a small C
publisher (bench/lcm_flood.c, ~2 us of CPU per message where Python spends ~10), paced on the
wall clock; it is lossless when the logger's summary has exactly N
frames, ticks 1..N, no gap. The rates go up until one is lost or the publisher cannot keep up
(achieved < 98 % of offered), so the flood can go past the target. The logger's memory is its
anonymous resident set (RssAnon) sampled every 0.2 s: "flat" means its growth during the
flood is bounded by the LCM queue and one batch, not by the number of messages.

The bus is a private multicast port (7692, ttl=0): nothing leaves this machine and nobody
else's tools see the flood.
"""

from __future__ import annotations

import json
import os
import signal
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


def flood_once(tmp: Path, rate_hz: float, seconds: float) -> dict:
    from aeroctl.link import new_message

    n = int(rate_hz * seconds)
    t = new_message("telemetry_t")
    t.n_states, t.y_plunge_m = 12, 1e-3
    template = t.encode()  # lcm_flood sets tick and time_us of message k to k, 1000 k
    out = tmp / f"logflood{int(rate_hz)}"
    log = start_logger(out, URL)
    res = {"offered_hz": rate_hz, "sent": n}
    rss = []
    try:
        if not _wait_line(log, "log:", 180.0):
            res["error"] = "logger did not start"
            return res
        rss.append(_rss_anon_kib(log.pid))
        cpu0 = _cpu_s(log.pid)
        pub = subprocess.Popen(
            [str(FLOOD), URL, "AEROCTL_TELEMETRY", repr(rate_hz), str(n)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        pub.stdin.write(template)
        pub.stdin.close()
        while pub.poll() is None:
            rss.append(_rss_anon_kib(log.pid))
            time.sleep(0.2)
        outp = pub.stdout.read().decode()
        pub.stdout.close()
        pub.stderr.close()
        took = float(outp.split(" in ")[1].split()[0]) if " in " in outp else float("inf")
        res["achieved_hz"] = n / took
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:  # the logger catches up; memory still sampled
            rss.append(_rss_anon_kib(log.pid))
            time.sleep(0.2)
        cpu1 = _cpu_s(log.pid)
        if cpu0 is not None and cpu1 is not None:
            res["logger_cpu_s"] = cpu1 - cpu0
    finally:
        log.send_signal(signal.SIGTERM)  # it drains what is queued, then writes its summary
        try:
            log.wait(timeout=120)
        except subprocess.TimeoutExpired:
            log.kill()
            log.wait()
        log.stderr.close()
    if not judge_logger_summary(out, n, rate_hz, res):
        return res
    if res.get("logger_cpu_s") and res["received"]:
        # CPU the logger spent per message received: its rate on one free core, whatever the load
        res["logger_cpu_us_per_msg"] = 1e6 * res["logger_cpu_s"] / res["received"]
        res["logger_capacity_msgs_per_cpu_s"] = res["received"] / res["logger_cpu_s"]
    r = [x for x in rss if x is not None]
    if r:
        res["rss_anon_kib_start"], res["rss_anon_kib_max"] = r[0], max(r)
        res["rss_anon_growth_kib"] = max(r) - r[0]
    return res


def ingest_rate(
    tmp: Path, rates=(10_000, 25_000, 50_000, 75_000, 100_000), seconds: float = 3.0, target_hz: float = 50_000
) -> dict:
    """Run the rates in increasing order until one loses a message. ``sustained_lossless_hz``
    is the highest lossless rate the publisher really offered (kept up); on a loaded machine
    the publisher falls behind first, so the logger's CPU per message is reported too."""
    runs, best = [], 0.0
    for r in rates:
        res = flood_once(tmp, float(r), seconds)
        runs.append(res)
        if not res.get("lossless"):
            break
        if res.get("kept_up"):
            best = float(r)
    caps = [
        r["logger_capacity_msgs_per_cpu_s"] for r in runs if r.get("lossless") and "logger_capacity_msgs_per_cpu_s" in r
    ]
    return {
        "runs": runs,
        "sustained_lossless_hz": best,
        "target_hz": target_hz,
        "logger_capacity_msgs_per_cpu_s": max(caps) if caps else None,
        "ratio_over_target": best / target_hz,
        "seconds_per_run": seconds,
        "lcm_url": URL,
        "load_avg": os.getloadavg(),
        "how": "telemetry_t published on a private LCM bus from one process, aeroctl log "
        "recording; loss from the logger's summary, memory from /proc RssAnon",
    }


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        print(json.dumps(ingest_rate(Path(td)), indent=2))
