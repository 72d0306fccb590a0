"""``aeroctl closedloop``: closed-loop eigen sweep of a gain set, stable airspeed range, plot."""

from __future__ import annotations

import math
from pathlib import Path

from ..cliutil import add_json_arg, finite_float, output_dir, print_json
from ..errors import UserError
from ..paths import BUILD_DIR, REPO_ROOT


def register(sub) -> None:
    p = sub.add_parser(
        "closedloop", help="closed-loop eigenvalues of a gain set over airspeed",
        description="Sweep the closed-loop eigenvalues of a gain set over airspeed, with "
        "full-state feedback and with the observer in the loop (plant at the sweep airspeed, "
        "discretised at the tick; the entry covering that airspeed as controller), find the "
        "stable interval by root bracketing, the least damping ratio, and write a root-locus PNG.")
    p.add_argument("--gains", required=True, metavar="FILE", help="gain-set file")
    p.add_argument("--model", metavar="FILE",
                   help="plant model (default: the gain set's own model file)")
    p.add_argument("--umin", type=finite_float, default=0.5, metavar="U",
                   help="lowest sweep airspeed [m/s] (default 0.5)")
    p.add_argument("--umax", type=finite_float, default=40.0, metavar="U",
                   help="highest sweep airspeed [m/s] (default 40)")
    p.add_argument("--points", type=int, default=157, metavar="N",
                   help="grid points (default 157); interval ends are refined by bracketing")
    p.add_argument("--out", metavar="DIR", help="folder for closedloop.png "
                   "(default build/closedloop/<name>)")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..closedloop import plot_closed_loop, sweep_gainset
    from ..gainset import load_gainset
    from ..model import load_model

    if args.umin <= 0:
        raise UserError(f"--umin must be > 0 m/s, got {args.umin}")
    if args.umin >= args.umax:
        raise UserError(f"--umin ({args.umin}) must be below --umax ({args.umax})")
    if args.umax > 80:
        raise UserError(f"--umax must be <= 80 m/s, got {args.umax}")
    if not 3 <= args.points <= 20000:
        raise UserError(f"--points must be in 3..20000, got {args.points}")
    gs = load_gainset(args.gains)
    if args.model:
        rig = load_model(args.model)
    else:
        mp = Path(gs.meta["model_file"])
        rig = load_model(mp if mp.is_absolute() else REPO_ROOT / mp)
        if rig.content_sha256 != gs.meta["model_sha256"]:
            raise UserError(f"gain set {args.gains}: model file {mp} changed since the design "
                            "(sha256 differs); pass --model to analyse against it anyway")
    out = output_dir(args.out or str(BUILD_DIR / "closedloop" / gs.name))
    res = sweep_gainset(rig, gs, args.umin, args.umax, args.points)
    png = out / "closedloop.png"
    plot_closed_loop(res, png, title=gs.name)
    if args.json:
        d = res.to_json()
        d["png"] = str(png)
        print_json(d)
        return 0
    print(f"gain set         {args.gains} ({gs.name}), design {gs.design_speeds_mps} m/s")
    lo, hi = gs.valid_range_mps
    print(f"valid range      {lo:.3f} .. {hi:.3f} m/s (from the file)")
    if res.stable_range_mps:
        a, b = res.stable_range_mps
        print(f"stable (observer)   {a:.3f} .. {b:.3f} m/s")
    else:
        print("stable (observer)   nowhere around the design airspeed")
    if res.stable_range_full_state_mps:
        a, b = res.stable_range_full_state_mps
        print(f"stable (full state) {a:.3f} .. {b:.3f} m/s")
    if res.min_damping_ratio is not None and not math.isnan(res.min_damping_ratio):
        print(f"least damping    {res.min_damping_ratio:.4f} at {res.critical_speed_mps:.2f} m/s")
    for n in res.notes:
        print(f"note             {n}")
    print(f"root locus       {png}")
    return 0
