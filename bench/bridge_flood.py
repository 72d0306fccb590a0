"""Bridge + logger sustained telemetry rate: flood `aeroctl bridge` through a
pty with telemetry frames at a set rate while `aeroctl log` records the LCM bus, then count
what the logger's summary says it received.

A run at rate R sends N frames with ticks 1..N (decimation 1, as the firmware at its full tick
rate) paced on the wall clock; it is lossless when the logger saw exactly N telemetry frames
from tick 1 to N with no gap. The sustained rate is the highest offered rate that is lossless
and that the generator actually kept up (achieved >= 98 % of offered: a pty blocks the writer
when the bridge falls behind, which would otherwise hide the loss as a slower stream).

The LCM bus is a private multicast port (not the default 7667) so other tools on the machine
never see the flood.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tty
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "groundstation"))
PY = REPO / ".venv" / "bin" / "python"
# the ops-only entry point: the same verbs as `aeroctl`, without importing the analysis stack
OPS = [str(PY), "-m", "aeroctl.ops.cli"]
URL = "udpm://239.255.76.67:7691?ttl=0"


def _frames(n: int) -> list[bytes]:
    from aeroctl.link import encode_frame, load_channels, new_message

    table = load_channels()
    ch = table.get("telemetry_t")
    out = []
    for k in range(1, n + 1):
        t = new_message("telemetry_t")
        t.tick, t.time_us, t.n_states = k, k * 1000, 12
        t.y_plunge_m = 1e-3 * (k % 100)
        out.append(encode_frame(ch, t))
    return out


def _wait_for(proc, text: str, timeout_s: float) -> bool:
    """Read proc's stderr lines until one contains text (non-blocking reads, bounded wait)."""
    os.set_blocking(proc.stderr.fileno(), False)
    buf, t_end = b"", time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        try:
            chunk = proc.stderr.read()
        except BlockingIOError:
            chunk = None
        if chunk:
            buf += chunk
            if text.encode() in buf:
                return True
        if proc.poll() is not None:
            return False
        time.sleep(0.02)
    return False


def start_logger(out: Path, url: str = URL, extra: tuple = ()) -> subprocess.Popen:
    """``aeroctl log`` into ``out`` on the LCM network ``url`` (``extra``: more of its
    arguments), its stderr (progress lines) piped."""
    return subprocess.Popen(
        OPS + ["log", "--out", str(out), "--force", "--lcm-url", url, *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )


def flood_once(tmp: Path, rate_hz: float, seconds: float) -> dict:
    """One run at rate_hz for `seconds`: returns sent/received counts and the verdict."""
    n = int(rate_hz * seconds)
    frames = _frames(n)
    master, slave = os.openpty()
    tty.setraw(slave)
    port = os.ttyname(slave)
    out = tmp / f"flood{int(rate_hz)}"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = start_logger(out)
    br = subprocess.Popen(
        OPS + ["bridge", "--port", port, "--lcm-url", URL, "--no-heartbeat"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )
    res = {"offered_hz": rate_hz, "sent": n}
    try:
        # Both tools up: the bridge says "connected", the logger prints its first progress
        # line from inside its receive loop (subscribed). Imports can take long on a loaded
        # machine, hence the generous bound.
        if not _wait_for(br, "connected", 180.0):
            res["error"] = "bridge did not connect"
            return res
        if not _wait_for(log, "log:", 180.0):
            res["error"] = "logger did not start"
            return res
        t0 = time.perf_counter()
        sent = 0
        while sent < n:
            due = min(n, int((time.perf_counter() - t0) * rate_hz) + 1)
            if due > sent:
                os.write(master, b"".join(frames[sent:due]))
                sent = due
            else:
                time.sleep(0.0005)
        gen_s = time.perf_counter() - t0
        res["achieved_hz"] = n / gen_s
        time.sleep(1.5)  # let the bridge and logger drain
    finally:
        br.send_signal(signal.SIGTERM)
        log.send_signal(signal.SIGTERM)
        for p in (br, log):
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        # The bridge's own account of the run (published / dropped counters) locates a loss.
        try:
            tail = (br.stderr.read() or b"").decode(errors="replace")
        except BlockingIOError:
            tail = ""
        stopped = [ln for ln in tail.splitlines() if "stopped:" in ln]
        if stopped:
            res["bridge_stats"] = stopped[-1].split("stopped:", 1)[1].strip()
        for p in (br, log):
            p.stderr.close()
        os.close(master)
        os.close(slave)
    judge_logger_summary(out, n, rate_hz, res)
    return res


def judge_logger_summary(out: Path, n: int, rate_hz: float, res: dict) -> bool:
    """Fill ``res`` from the logger's ``out/summary.json`` after a flood of ticks 1..n offered at
    ``rate_hz`` (``res["achieved_hz"]`` set): received, missing, gaps, first/last tick, lossless
    (every tick, in order, none twice), kept_up (98 % of the offered rate). False, with
    ``res["error"]``, when there is no readable summary."""
    try:
        s = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        res["error"] = f"no logger summary: {exc}"
        return False
    tel = s.get("telemetry", {})
    res["received"] = tel.get("frames", 0)
    res["missing"] = n - res["received"]
    res["gaps"] = tel.get("gaps", 0)
    res["first_tick"], res["last_tick"] = s.get("first_tick"), s.get("last_tick")
    res["lossless"] = res["received"] == n and res["gaps"] == 0 and res["first_tick"] == 1 and res["last_tick"] == n
    res["kept_up"] = res["achieved_hz"] >= 0.98 * rate_hz
    return True


def sustained_rate(tmp: Path, rates=(500, 1000, 2000, 4000), seconds: float = 4.0, tick_hz: float = 1000.0) -> dict:
    """Runs the rates in increasing order, stops after the first failure."""
    if not PY.exists():
        return {"status": "pending: .venv missing"}
    runs = []
    best = 0.0
    for r in rates:
        res = flood_once(tmp, float(r), seconds)
        runs.append(res)
        if res.get("lossless") and res.get("kept_up"):
            best = float(r)
        else:
            break
    return {
        "runs": runs,
        "sustained_lossless_hz": best,
        "load_avg": os.getloadavg(),
        "firmware_tick_hz": tick_hz,
        "ratio_over_full_tick_rate": best / tick_hz,
        "seconds_per_run": seconds,
        "lcm_url": URL,
        "how": "telemetry frames through a pty into aeroctl bridge, "
        "aeroctl log on the bus; loss from the logger's summary",
    }


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        print(json.dumps(sustained_rate(Path(td)), indent=2))
