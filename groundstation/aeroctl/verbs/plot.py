"""``aeroctl plot RUN``: the figures of ``aeroctl sim`` from a run recorded by ``aeroctl log``."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="PNG figures of a recorded run (aeroctl log)",
        description="Read RUN/lcm.log (or RUN/telemetry.rrd) and draw the "
        "response (plunge, pitch, flap) and observer-estimate figures. The "
        "firmware's measured h and alpha stand in for the true state.",
    )
    p.add_argument("run", metavar="RUN", help="run folder written by 'aeroctl log'")
    p.add_argument(
        "--source",
        choices=("auto", "lcm", "rrd"),
        default="auto",
        help="which recording to read (default: lcm.log if present)",
    )
    p.add_argument("--out", metavar="DIR", default=None, help="folder for the PNGs (default RUN)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..cliutil import output_dir
    from ..ops.runlog import load_recorded_run
    from ..plots import plot_estimates, plot_responses

    rec = load_recorded_run(args.run, args.source)
    out = output_dir(args.out) if args.out else Path(args.run)
    name = rec.meta.get("gain_set_name", "")
    title = f"{Path(args.run).name}" + (f" (gains {name})" if name else "")
    plot_responses({"recorded": rec}, out / "response.png", title=title)
    plot_estimates(rec, out / "estimates.png", title=f"{title}: observer estimate vs measured")
    print(f"wrote {out / 'response.png'} and {out / 'estimates.png'} from {rec.meta['source']}")
    return 0
