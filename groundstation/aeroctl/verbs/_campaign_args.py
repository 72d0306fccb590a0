"""Options and output shared by ``aeroctl sweep`` and ``aeroctl montecarlo``."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from ..campaign import VERDICTS, plot_verdict_map, summary
from ..cliutil import add_json_arg, add_model_arg, number_type, print_json
from ..errors import UserError
from ..paths import BUILD_DIR, GAIN_SETS_DIR
from ..simrun import Scenario

DEFAULT_GAINS = GAIN_SETS_DIR / "u19p06-h20.toml"


def add_common(p, name: str) -> None:
    add_model_arg(p)
    p.add_argument(
        "--gains", metavar="FILE", default=str(DEFAULT_GAINS), help="gain-set file (default gains/sets/u19p06-h20.toml)"
    )
    p.add_argument("--open-loop", action="store_true", help="never arm (the uncontrolled rig)")
    p.add_argument(
        "--duration",
        type=number_type(float, 0.0, 86400.0, lo_open=True, unit="s"),
        default=10.0,
        metavar="S",
        help="simulated seconds per run (default 10)",
    )
    p.add_argument("--cam", choices=("linear", "nonlinear"), default="nonlinear", help="pitch cam (default nonlinear)")
    p.add_argument(
        "--friction",
        choices=("none", "coulomb"),
        default="coulomb",
        help="friction model (default coulomb, the model file's magnitudes)",
    )
    p.add_argument("--numeric", choices=("float", "fixed"), default="float", help="firmware build (default float)")
    p.add_argument(
        "--workers",
        type=number_type(int, 1, 4096),
        default=None,
        metavar="N",
        help=f"runner processes at once (default: every core, {os.cpu_count()} here)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on Dask distributed: 'local' starts a LocalCluster of --workers processes, "
        "else a scheduler address (tcp://HOST:8786; its workers need this repository "
        "built at the same path)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=str(BUILD_DIR / name),
        help=f"folder for the verdict map and results.json (default build/{name})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_arg(p)


def base_scenario(args) -> Scenario:
    if not Path(args.model).is_file():
        raise UserError(f"--model {args.model}: no such file")
    if not args.open_loop and not Path(args.gains).is_file():
        raise UserError(f"--gains {args.gains}: no such file")
    return Scenario(
        name="base",
        model=str(Path(args.model).resolve()),
        gains=None if args.open_loop else str(Path(args.gains).resolve()),
        open_loop=args.open_loop,
        speed_mps=0.0,
        duration_s=args.duration,
        cam=args.cam,
        friction=args.friction,
        numeric=args.numeric,
    )


def report(
    args,
    kind: str,
    results: list[dict],
    points: list[tuple[float, float, str]],
    table: str,
    extra: dict,
    wall_s: float,
    grid: bool,
    title: str,
) -> int:
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot create folder: {exc.strerror}") from None
    png = plot_verdict_map(points, out / "verdict_map.png", title, grid)
    s = summary(results)
    doc = {
        "campaign": kind,
        **extra,
        "summary": s,
        "wall_s": wall_s,
        "runs_per_s": len(results) / wall_s if wall_s > 0 else None,
        "simulated_s_per_wall_s": sum(r["duration_s"] for r in results) / wall_s if wall_s > 0 else None,
        "engine": f"dask {args.dask}" if args.dask else f"{args.workers or os.cpu_count()} local workers",
        "files": {"verdict_map_png": str(png), "results_json": str(out / "results.json")},
        "runs": results,
    }
    import json

    (out / "results.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    if args.json:
        print_json(doc)
        return 0
    print(table)
    print()
    print(f"{'verdict':<10} runs")
    for v in VERDICTS:
        if v in s["verdicts"]:
            print(f"{v:<10} {s['verdicts'][v]}")
    if s["trip_reasons"]:
        print("trips     " + ", ".join(f"{k} {n}" for k, n in sorted(s["trip_reasons"].items())))
    if s["settling_time_s"]:
        print(
            f"settling  median {s['settling_time_s']['median']:.2f} s, max {s['settling_time_s']['max']:.2f} s (decayed runs)"
        )
    print(
        f"runs      {len(results)} in {wall_s:.1f} s wall ({doc['runs_per_s']:.1f} runs/s, "
        f"{doc['simulated_s_per_wall_s']:.0f} s simulated per s, {doc['engine']})"
    )
    print(f"map       {png}")
    print(f"results   {out / 'results.json'}")
    sys.stdout.flush()
    return 0


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.s = time.perf_counter() - self.t0
