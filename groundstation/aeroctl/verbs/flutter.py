"""``aeroctl flutter``: open-loop flutter analysis of a rig model."""

from __future__ import annotations

import sys

from ..cliutil import add_json_arg, add_model_arg, add_sweep_range_args, finite_float, output_dir, print_json
from ..paths import BUILD_DIR


def register(sub) -> None:
    p = sub.add_parser(
        "flutter",
        help="open-loop flutter speed, frequency and root locus",
        description="Sweep the open-loop eigenvalues of the rig model over airspeed, find the "
        "flutter speed by root bracketing (not the nearest grid point), the flutter frequency, "
        "the zero-wind coupled frequencies and the branch that goes unstable, and write a "
        "root-locus PNG.",
    )
    add_model_arg(p)
    add_sweep_range_args(p, 40.0)
    p.add_argument(
        "--step",
        type=finite_float,
        default=0.1,
        metavar="DU",
        help="grid step [m/s] (default 0.1); the flutter speed is refined by root finding",
    )
    p.add_argument(
        "--states",
        type=int,
        choices=(12, 8),
        default=12,
        help="12-state Jones model (default, the paper's) or the minimal 8-state one",
    )
    p.add_argument(
        "--out",
        default=str(BUILD_DIR / "flutter"),
        metavar="DIR",
        help="folder for root_locus.png (default build/flutter)",
    )
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..flutter import plot_root_locus, progress_printer, sweep, validate_sweep
    from ..model import load_model

    validate_sweep(args.umin, args.umax, args.step)
    rig = load_model(args.model)
    out = output_dir(args.out)
    res = sweep(rig, args.umin, args.umax, args.step, args.states, progress=progress_printer("flutter sweep"))
    png = out / "root_locus.png"
    plot_root_locus(res, png, title=rig.name)
    if args.json:
        d = res.to_json()
        d["model"] = args.model
        d["png"] = str(png)
        print_json(d)
        return 0
    zw = ", ".join(f"{f:.3f}" for f in res.zero_wind_freqs_hz)
    print(f"rig model        {rig.name} ({args.model}), {args.states} states")
    print(f"zero-wind modes  {zw} Hz")
    if res.flutter_speed_mps is None:
        print(f"flutter          none between {args.umin} and {args.umax} m/s")
    else:
        print(f"flutter speed    {res.flutter_speed_mps:.3f} m/s")
        print(f"flutter freq     {res.flutter_freq_hz:.3f} Hz")
        print(f"unstable branch  {res.unstable_branch} (starts at {res.branch_freq0_hz[res.unstable_branch]:.3f} Hz)")
    print(f"root locus       {png}")
    sys.stdout.flush()
    return 0
