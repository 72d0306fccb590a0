"""``aeroctl log``: record the bus: telemetry.rrd, lcm.log and summary.json

Subscribe to every AEROCTL_* channel; write an LCM event log (lcm-logplayer replays it), a rerun
recording of the telemetry in batched columns, and at the end a summary (duration, messages,
tick gaps, firmware restarts, dropped frames). Stops on Ctrl-C, SIGTERM or --duration without
losing what was received. A write error or a disk running full stops it with one line and exit
code 6, the files written so far readable.
"""

from __future__ import annotations

import json

from ..ops.bus import add_lcm_arg
from ..cliutil import add_verb, number_type
from .bridge import add_duration_arg


def register(sub) -> None:
    p = add_verb(sub, __doc__)
    p.add_argument("--out", metavar="RUN", required=True, help="run folder to write")
    add_duration_arg(p)
    p.add_argument("--force", action="store_true", help="overwrite an existing recording in RUN")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--reserve-mb",
        type=number_type(float, 0.0, 1e6, lo_open=True, unit="MiB"),
        default=None,
        metavar="MB",
        help="stop (exit 6, files readable) when less than MB MiB are free on RUN's file system; "
        "refuse to start below twice that (default 32)",
    )
    p.add_argument(
        "--receiver",
        choices=("auto", "c", "lcm"),
        default="auto",
        help="c: the C receiver of udpm:// (no Python call per message); lcm: lcm-python's (any "
        "transport); auto (default): the C one where it can run, else lcm-python's with a notice",
    )
    add_lcm_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.logger import TelemetryLogger

    from ..ops.logger import RESERVE_MB

    lg = TelemetryLogger(
        args.out,
        args.lcm_url,
        progress=not args.quiet,
        force=args.force,
        reserve_mb=RESERVE_MB if args.reserve_mb is None else args.reserve_mb,
        receiver=args.receiver,
    )
    s = lg.run(args.duration)
    t = s["telemetry"]
    print(
        f"log {args.out}: {s['duration_s']:.1f} s, {sum(s['messages'].values())} messages, "
        f"{t['frames']} telemetry (every {t['decimation_ticks']} ticks), {t['gaps']} gaps "
        f"({t['missing_frames']} frames missing), {t['restarts']} firmware restarts, "
        f"{s['firmware_rx_frames_dropped']} frames dropped by the firmware"
    )
    if args.quiet:
        return 0
    print(json.dumps(s["messages"]))
    return 0
