"""Feed ``aeroctl log``'s recorder N telemetry messages through an in-process LCM bus
(memq://) the way its receive loop handles them (bursts of ``HANDLE_BURST``, then the
loop's bookkeeping), sampling its anonymous resident memory; prints one JSON line.

usage: logger_memory_driver.py OUT_DIR N [c]  (ticks 1..N; no timing, no network)

With ``c`` the recorder has its C receiver on a loopback-only udpm URL (a random port, ttl=0)
and each burst is published there and taken until all of it arrived (nothing can be lost: a
burst is a small part of the socket's buffer; a loss fails the run).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "groundstation"))

from aeroctl.link import new_message  # noqa: E402
from aeroctl.ops import logger as lg  # noqa: E402
from aeroctl.ops.bus import LcmPump  # noqa: E402


def rss_anon_kib() -> int:
    for line in Path(f"/proc/{os.getpid()}/status").read_text().splitlines():
        if line.startswith("RssAnon:"):
            return int(line.split()[1])
    raise RuntimeError("no RssAnon in /proc/self/status")


def main(out: str, n: int, receiver: str = "lcm") -> None:
    t = new_message("telemetry_t")
    t.n_states, t.y_plunge_m = 12, 1e-3
    msg = bytearray(t.encode())  # the tick is the first field: bytes 8..15, big endian
    if receiver == "c":
        import random

        import lcm

        url = f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0"
        L = lg.TelemetryLogger(out, url, progress=False, receiver="c")
        pub = lcm.LCM(url)
        taken = 0
    else:
        L = lg.TelemetryLogger(out, "memq://", progress=False)
        pump = LcmPump(L.lc)
        pub = L.lc
    base = rss_anon_kib()
    samples = []
    k = 0
    while k < n:
        for _ in range(min(lg.HANDLE_BURST, n - k)):
            k += 1
            msg[8:16] = k.to_bytes(8, "big")
            pub.publish("AEROCTL_TELEMETRY", bytes(msg))
        if receiver == "c":
            while taken < k:
                tk = L.rx.take(1000)
                L._absorb(tk)
                taken += tk.n_events
                lost = tk.totals["dropped_socket"] + tk.totals["dropped_full"]
                if lost or tk.done:
                    raise SystemExit(f"the C receiver lost {lost} messages (done={tk.done})")
        else:
            while pump.handle_many(0, lg.HANDLE_BURST) > 0:
                pass
        L._service(time.monotonic())
        samples.append((k, rss_anon_kib() - base))
    L._flush()
    if L.rx is not None:
        L.rx.close()
    L.rrd.close()
    L.events.close()
    L.write_summary(0.0)
    print(json.dumps({"n": n, "samples": samples, "flush_rows": lg.FLUSH_ROWS}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), *sys.argv[3:4])
