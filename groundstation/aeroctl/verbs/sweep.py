"""``aeroctl sweep``: the closed (or open) loop over a grid of airspeed x initial condition."""

from __future__ import annotations

import math

from ..campaign import parse_range, run_campaign, sweep_scenarios, verdict_table
from ..errors import UserError
from ._campaign_args import Timer, add_common, base_scenario, report


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="airspeed x initial condition grid on every core: verdict map, table, JSON",
        description="Run the firmware host build against the simulated rig for every airspeed x "
        "plunge release (x pitch release) of a grid, many runs per runner process and one "
        "process per core (or on Dask), and report each run's verdict (decayed, decaying, lco, "
        "diverged, tripped) as a table, a verdict map PNG over speed and amplitude, and JSON. "
        "Ranges are A:B:STEP (inclusive) or comma lists.",
    )
    p.add_argument("--speeds", metavar="RANGE", default="10:30:2", help="airspeeds [m/s] (default 10:30:2)")
    p.add_argument(
        "--amplitudes",
        metavar="RANGE",
        default="0.002:0.02:0.002",
        help="plunge release h0 [m] (default 0.002:0.02:0.002)",
    )
    p.add_argument(
        "--alpha-deg",
        metavar="RANGE",
        default="0",
        help="pitch release [deg] (default 0; several values multiply the grid)",
    )
    add_common(p, "sweep")
    p.set_defaults(func=run)


def run(args) -> int:
    speeds = parse_range(args.speeds, "--speeds")
    amps = parse_range(args.amplitudes, "--amplitudes")
    alphas = [math.radians(a) for a in parse_range(args.alpha_deg, "--alpha-deg")]
    if not all(0 <= u <= 60 for u in speeds):
        raise UserError("--speeds: airspeeds must be in [0, 60] m/s")
    if not all(abs(h) <= 0.04 for h in amps):
        raise UserError("--amplitudes: |h0| must be within the 0.04 m travel")
    if not all(abs(a) < 0.4 for a in alphas):
        raise UserError("--alpha-deg: |alpha0| must be below 0.4 rad (22.9 deg)")
    base = base_scenario(args)
    scs = sweep_scenarios(base, speeds, amps, alphas)
    with Timer() as tm:
        res = run_campaign(scs, workers=args.workers, dask=args.dask, progress=not args.no_progress, desc="sweep")
    points = [(sc.speed_mps, sc.ic_h_m, r["verdict"]) for sc, r in zip(scs, res)]
    for sc, r in zip(scs, res):
        r.update(speed_mps=sc.speed_mps, ic_h_m=sc.ic_h_m, ic_alpha_rad=sc.ic_alpha_rad)
    if len(alphas) > 1:  # the map shows the worst verdict over the pitch releases of a cell
        order = {"tripped": 4, "diverged": 3, "lco": 2, "decaying": 1, "decayed": 0}
        worst: dict = {}
        for u, h, v in points:
            if (u, h) not in worst or order[v] > order[worst[(u, h)]]:
                worst[(u, h)] = v
        points = [(u, h, v) for (u, h), v in worst.items()]
    what = "open loop" if base.open_loop else base.gains.rsplit("/", 1)[-1]
    title = f"sweep: {what}, {args.duration:g} s runs, cam {args.cam}, {len(scs)} runs" + (
        " (worst over pitch releases)" if len(alphas) > 1 else ""
    )
    extra = {
        "speeds_mps": speeds,
        "amplitudes_m": amps,
        "alphas_rad": alphas,
        "gains": base.gains,
        "model": base.model,
        "duration_s": args.duration,
        "cam": args.cam,
    }
    return report(args, "sweep", res, points, verdict_table(points), extra, tm.s, grid=True, title=title)
