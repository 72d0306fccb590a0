"""``aeroctl montecarlo``: random airspeed, initial condition, rig parameters and sensor noise."""

from __future__ import annotations

from pathlib import Path

from ..campaign import montecarlo_scenarios, parse_spread, run_campaign
from ..cliutil import number_type, parse_pair
from ..errors import UserError
from ._campaign_args import Timer, add_common, base_scenario, report

DEFAULT_SPREADS = (
    "pitch_inertia_kg_m2=10%",
    "pitch_stiffness_nm_per_rad=10%",
    "plunge_damping_kg_per_s=10%",
    "pitch_damping_kg_m2_per_s=10%",
)


def register(sub) -> None:
    p = sub.add_parser(
        "montecarlo",
        help="random airspeed, release and rig-parameter spreads on every core: verdicts, map, JSON",
        description="Draw RUNS scenarios: airspeed and plunge release uniform in their ranges, each "
        "--spread key of the model file uniform within its band, encoder noise uniform in --noise; "
        "run them (many per runner process, one process per core, or on Dask) and report the "
        "verdict counts, a verdict map PNG over speed and amplitude, and JSON.",
    )
    p.add_argument(
        "--runs", type=number_type(int, 1, 1_000_000), default=200, metavar="N", help="number of draws (default 200)"
    )
    p.add_argument(
        "--speed",
        metavar="A:B",
        default="19.06:19.06",
        help="airspeed range [m/s] (default 19.06, the gain set's design point)",
    )
    p.add_argument("--amplitude", metavar="A:B", default="0.01:0.01", help="plunge release range [m] (default 0.01)")
    p.add_argument(
        "--spread",
        metavar="KEY=PCT%",
        action="append",
        default=None,
        help="model-file key and its +- band, repeatable (default: "
        + ", ".join(DEFAULT_SPREADS)
        + "); --spread none for no parameter spread",
    )
    p.add_argument("--noise", metavar="A:B", default="0:1", help="encoder noise std dev range [counts] (default 0:1)")
    p.add_argument("--seed", type=number_type(int, 0, 2**63 - 1), default=9, help="random seed (default 9)")
    add_common(p, "montecarlo")
    p.set_defaults(func=run)


def run(args) -> int:
    speed, amp, noise = (
        parse_pair(text, what, ":", "A:B (or one value)", lo, hi, ordered=True)
        for text, what, lo, hi in (
            (args.speed, "--speed", 0.0, 60.0),
            (args.amplitude, "--amplitude", -0.04, 0.04),
            (args.noise, "--noise", 0.0, 1000.0),
        )
    )
    texts = args.spread if args.spread is not None else list(DEFAULT_SPREADS)
    spreads = [] if texts == ["none"] else [parse_spread(t) for t in texts]
    base = base_scenario(args)
    out = Path(args.out)
    try:
        (out / "models").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot create folder: {exc.strerror}") from None
    draws = montecarlo_scenarios(base, args.runs, speed, amp, spreads, noise, args.seed, out / "models")
    scs = [sc for sc, _ in draws]
    with Timer() as tm:
        res = run_campaign(scs, workers=args.workers, dask=args.dask, progress=not args.no_progress, desc="montecarlo")
    for (sc, vals), r in zip(draws, res):
        r.update(speed_mps=sc.speed_mps, ic_h_m=sc.ic_h_m, noise_counts=sc.noise_counts[0], params=vals)
    points = [(sc.speed_mps, sc.ic_h_m, r["verdict"]) for sc, r in zip(scs, res)]
    counts: dict = {}
    for r in res:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    table = (
        f"{args.runs} draws: U {speed[0]:g}..{speed[1]:g} m/s, h0 {amp[0] * 1e3:g}..{amp[1] * 1e3:g} mm, "
        f"noise {noise[0]:g}..{noise[1]:g} counts, "
        + (", ".join(f"{s.key} +-{s.fraction:.0%}" for s in spreads) or "no parameter spread")
    )
    what = "open loop" if base.open_loop else base.gains.rsplit("/", 1)[-1]
    title = f"montecarlo: {what}, {args.runs} draws, {args.duration:g} s runs, cam {args.cam}"
    extra = {
        "speed_range_mps": speed,
        "amplitude_range_m": amp,
        "noise_range_counts": noise,
        "spreads": {s.key: s.fraction for s in spreads},
        "seed": args.seed,
        "gains": base.gains,
        "model": base.model,
        "duration_s": args.duration,
        "cam": args.cam,
    }
    return report(args, "montecarlo", res, points, table, extra, tm.s, grid=False, title=title)
