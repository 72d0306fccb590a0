"""``aeroctl closedloop``: closed-loop eigen sweep of a gain set, stable airspeed range, plot."""

from __future__ import annotations

import math
from pathlib import Path

from ..cliutil import add_json_arg, add_sweep_range_args, output_dir, print_json
from ..errors import UserError
from ..paths import BUILD_DIR, REPO_ROOT


def register(sub) -> None:
    p = sub.add_parser(
        "closedloop",
        help="closed-loop eigenvalues of a gain set over airspeed",
        description="Analyse a gain set as it flies. Linear: the closed-loop eigenvalues over "
        "airspeed with full-state feedback and with the observer in the loop (plant at the sweep "
        "airspeed, discretised at the tick, the servo's PWM frame hold on the tick-rate "
        "controller, the quantised controller numbers; the entry covering that airspeed as "
        "controller), the stable interval by root bracketing (stable_range_mps) and the least "
        "damping ratio. Nonlinear: held_range_mps, the airspeeds at which the firmware (float and "
        "fixed builds) against the simulated rig holds every release of a fixed set "
        "(gains/README.md). Writes a root-locus PNG with both.",
    )
    p.add_argument("--gains", required=True, metavar="FILE", help="gain-set file")
    p.add_argument("--model", metavar="FILE", help="plant model (default: the gain set's own model file)")
    add_sweep_range_args(p, 50.0)
    p.add_argument(
        "--points",
        type=int,
        default=157,
        metavar="N",
        help="grid points (default 157); interval ends are refined by bracketing",
    )
    p.add_argument(
        "--no-held",
        action="store_true",
        help="skip the nonlinear held range (the firmware float and fixed builds "
        "against the plant for the documented releases, about a minute)",
    )
    p.add_argument("--out", metavar="DIR", help="folder for closedloop.png (default build/closedloop/<name>)")
    add_json_arg(p)
    p.set_defaults(func=run)


def _progress(i, n, u):
    import sys

    if sys.stderr.isatty():
        print(f"\rheld range: {i}/{n} airspeeds ({u:g} m/s)", end="" if i < n else "\n", file=sys.stderr, flush=True)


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
            raise UserError(
                f"gain set {args.gains}: model file {mp} changed since the design "
                "(sha256 differs); pass --model to analyse against it anyway"
            )
    out = output_dir(args.out or str(BUILD_DIR / "closedloop" / gs.name))
    res = sweep_gainset(rig, gs, args.umin, args.umax, args.points)
    held = None
    if not args.no_held:
        from ..heldrange import held_range

        mp = args.model or str(REPO_ROOT / gs.meta["model_file"])
        held = held_range(
            args.gains,
            gs.design_speeds_mps,
            lo=max(0.5, args.umin),
            hi=min(50.0, args.umax),
            model=mp,
            progress=None if args.json else _progress,
        )
    png = out / "closedloop.png"
    plot_closed_loop(res, png, title=gs.name, held_range_mps=held.held_range_mps if held else None)
    if args.json:
        d = res.to_json()
        if held is not None:
            d.update(held.to_json())
        d["file_stable_range_mps"] = gs.design.get("stable_range_mps")
        d["file_held_range_mps"] = gs.design.get("held_range_mps")
        d["png"] = str(png)
        print_json(d)
        return 0
    print(f"gain set         {args.gains} ({gs.name}), design {gs.design_speeds_mps} m/s")
    lo, hi = gs.valid_range_mps
    print(f"valid range      {lo:.3f} .. {hi:.3f} m/s (from the file)")
    if res.stable_range_mps:
        a, b = res.stable_range_mps
        print(f"stable (observer)   {a:.3f} .. {b:.3f} m/s (linear, frame hold, quantised)")
    else:
        print("stable (observer)   nowhere around the design airspeed")
    if held is not None:
        if held.held_range_mps:
            a, b = held.held_range_mps
            print(f"held (nonlinear SIL) {a:.3f} .. {b:.3f} m/s ({held.runs} runs)")
        else:
            print("held (nonlinear SIL) nowhere")
        for k, f in (("above", held.first_failure_above), ("below", held.first_failure_below)):
            if f:
                print(
                    f"  first failure {k}: {f['release']} at {f['airspeed_mps']:g} m/s, {f['numeric']} "
                    f"build: {f['verdict']}{' (' + f['trip'] + ')' if f['trip'] else ''}"
                )
        for n in held.notes:
            print(f"note             {n}")
    if res.stable_range_full_state_mps:
        a, b = res.stable_range_full_state_mps
        print(f"stable (full state) {a:.3f} .. {b:.3f} m/s")
    if res.min_damping_ratio is not None and not math.isnan(res.min_damping_ratio):
        print(f"least damping    {res.min_damping_ratio:.4f} at {res.critical_speed_mps:.2f} m/s")
    for n in res.notes:
        print(f"note             {n}")
    print(f"root locus       {png}")
    return 0
