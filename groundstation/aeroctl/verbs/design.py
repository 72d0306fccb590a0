"""``aeroctl design``: LQR + Kalman predictor at one airspeed or a schedule, quantised, checked,
written as a gain-set file."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from ..cliutil import add_json_arg, add_model_arg, finite_float, output_dir, print_json
from ..errors import UserError
from ..paths import BUILD_DIR, REPO_ROOT


def _name_value(text: str):
    """argparse type: NAME=NUMBER (``inf`` allowed, for "no weight")."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k.strip(), float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number in {text!r}") from None


def _frac_bits(text: str):
    out = {}
    for part in text.split(","):
        if "=" not in part:
            raise argparse.ArgumentTypeError(f"expected KEY=BITS[,KEY=BITS], got {text!r}")
        k, v = part.split("=", 1)
        try:
            out[k.strip()] = int(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer in {part!r}") from None
    return out


def register(sub) -> None:
    p = sub.add_parser(
        "design",
        help="LQR + Kalman gain set at one airspeed or a schedule",
        description="Design a discrete LQR (Bryson weights) and steady-state Kalman predictor "
        "for the rig at the firmware tick, at one airspeed (--speed) or a schedule of airspeeds "
        "(--schedule), quantise to the fixed-point formats, check the quantised closed loop, and "
        "write an immutable gain-set file plus a closed-loop root-locus PNG.",
    )
    add_model_arg(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--speed", type=finite_float, metavar="U", help="single design airspeed [m/s], e.g. 19.06")
    g.add_argument(
        "--schedule", metavar="LIST", help="design airspeeds: start:stop:step or a comma list [m/s], e.g. 1:37:6"
    )
    p.add_argument("--out", required=True, metavar="FILE", help="gain-set file to write (.toml)")
    p.add_argument("--name", help="gain-set name (default: the file name without .toml)")
    p.add_argument("--description", default="", help="free text stored in [meta]")
    p.add_argument(
        "--tick-hz",
        type=finite_float,
        default=1000.0,
        metavar="HZ",
        help="firmware tick the design is discretised at (default 1000)",
    )
    p.add_argument(
        "--weights", metavar="FILE", help="weights file overriding the defaults (see gains/weights/paper.toml)"
    )
    p.add_argument(
        "--weight",
        type=_name_value,
        action="append",
        default=[],
        metavar="NAME=MAX",
        help="largest allowed value of a state or beta_com (Bryson), 'inf' = no "
        "weight; repeatable, applied after --weights",
    )
    p.add_argument(
        "--max-flap-rate",
        type=finite_float,
        metavar="RAD_S",
        help="bound the flap rate: Bryson weight on the servo model's flap-rate state "
        "beta_dot with this largest allowed value (the committed schedule uses the "
        "servo's 4.75 rad/s limit; see gains/README.md); same as --weight beta_dot=RAD_S",
    )
    p.add_argument(
        "--no-held",
        action="store_true",
        help="skip the nonlinear held-range runs (a study: the file then has no "
        "held_range_mps and its intervals are the linear ones)",
    )
    p.add_argument(
        "--process-noise",
        type=_name_value,
        action="append",
        default=[],
        metavar="NAME=PSD",
        help="process-noise PSD on a state's derivative; repeatable",
    )
    p.add_argument(
        "--states",
        type=int,
        choices=(12, 8),
        default=12,
        help="12-state Jones model (default, the state contract) or 8-state",
    )
    p.add_argument(
        "--max-margin-loss",
        type=finite_float,
        default=0.05,
        metavar="FRAC",
        help="refuse if quantisation shrinks the slowest oscillatory decay rate by "
        "more than this fraction (default 0.05)",
    )
    p.add_argument(
        "--frac-bits",
        type=_frac_bits,
        metavar="K=B,...",
        help="override chosen fractional bits (phi,gamma,l,c,k,x,y,u), for study",
    )
    p.add_argument(
        "--zero-feedback",
        action="store_true",
        help="K = 0 (observer only): a set to arm without control, so the firmware "
        "excites the open-loop rig (identification below the flutter speed)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing gain-set file")
    p.add_argument("--png-dir", metavar="DIR", help="folder for closedloop.png (default build/design/<name>)")
    add_json_arg(p)
    p.set_defaults(func=run)


def _rel(path: str) -> str:
    p = Path(path).resolve()
    try:
        return str(p.relative_to(REPO_ROOT))
    except ValueError:
        return str(p)


def _progress(i, n, u):
    if sys.stderr.isatty():
        print(f"\rheld range: {i}/{n} airspeeds ({u:g} m/s)", end="" if i < n else "\n", file=sys.stderr, flush=True)


def run(args) -> int:
    from ..closedloop import plot_closed_loop
    from ..design import apply_weight_overrides, default_weights, design_gainset, load_weights
    from ..design import parse_speeds
    from ..gainset import load_gainset, write_gainset
    from ..model import load_model

    out = Path(args.out)
    if out.suffix != ".toml":
        raise UserError(f"--out {args.out}: a gain-set file must end in .toml")
    if out.exists() and not args.force:
        raise UserError(
            f"--out {args.out}: already exists; a gain set is never edited in place (choose a new name, or --force)"
        )
    if not out.parent.is_dir():
        raise UserError(f"--out {args.out}: folder {out.parent} does not exist")
    name = args.name or out.stem
    speeds = [args.speed] if args.speed is not None else parse_speeds(args.schedule)
    from ..policy import load_policy

    cap = load_policy()["airspeed_max_m_s"]
    if args.speed is not None and not 0.5 <= args.speed <= cap:
        raise UserError(f"--speed must be in [0.5, {cap:g}] m/s, got {args.speed}")
    if not 10 <= args.tick_hz <= 100_000:
        raise UserError(f"--tick-hz must be in [10, 100000] Hz, got {args.tick_hz}")
    rig = load_model(args.model)
    w = default_weights(rig, args.states)
    if args.weights:
        w = load_weights(args.weights, w)
    over = dict(args.weight)
    if args.max_flap_rate is not None:
        if not args.max_flap_rate > 0:
            raise UserError(f"--max-flap-rate must be > 0 rad/s, got {args.max_flap_rate}")
        over["beta_dot"] = args.max_flap_rate
    w = apply_weight_overrides(w, over, dict(args.process_noise), where="--weight/--process-noise: ")
    png_dir = Path(args.png_dir) if args.png_dir else BUILD_DIR / "design" / name
    command = (
        "aeroctl design " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if len(sys.argv) > 2 and sys.argv[1] == "design"
        else ""
    )
    res = design_gainset(
        rig,
        speeds,
        name=name,
        model_file=_rel(args.model),
        tick_hz=args.tick_hz,
        weights=w,
        n_states=args.states,
        max_margin_loss=args.max_margin_loss,
        q_override=args.frac_bits,
        description=args.description,
        command=command,
        feedback=not args.zero_feedback,
    )
    png_dir = output_dir(str(png_dir))
    from ..design import apply_analysis

    cl, held = apply_analysis(
        rig, res.doc, args.model, held=not args.no_held, progress=None if args.json else _progress
    )
    write_gainset(res.doc, out, force=args.force)
    gs = load_gainset(out)
    png = png_dir / "closedloop.png"
    plot_closed_loop(cl, png, title=name, held_range_mps=held)
    summary = {
        "gainset": str(out),
        "name": name,
        "content_sha256": gs.content_sha256,
        "file_sha256": gs.file_sha256,
        "design_speeds_mps": gs.design_speeds_mps,
        "entries": [
            {
                "design_airspeed_mps": e.design_airspeed_mps,
                "valid_mps": [e.airspeed_lo_mps, e.airspeed_hi_mps],
                "observer_speed_ratio": e.checks["observer_speed_ratio"],
                "q": e.q,
                "margin_loss": e.checks["margin_loss"],
            }
            for e in gs.entries
        ],
        "stable_range_mps": cl.stable_range_mps,
        "held_range_mps": held,
        "valid_range_mps": list(gs.valid_range_mps),
        "min_damping_ratio": cl.min_damping_ratio,
        "png": str(png),
    }
    if args.json:
        print_json(summary)
        return 0
    print(
        f"gain set         {out} ({name}), {len(gs.entries)} entr{'y' if len(gs.entries) == 1 else 'ies'}, "
        f"tick {gs.tick_hz:g} Hz"
    )
    for e in summary["entries"]:
        lo, hi = e["valid_mps"]
        print(
            f"  U = {e['design_airspeed_mps']:6.2f} m/s  valid [{lo:.3f}, {hi:.3f})  observer "
            f"{e['observer_speed_ratio']:.2f}x faster  Q{e['q']}  margin loss "
            f"{100 * e['margin_loss']:.2g} %"
        )
    if cl.stable_range_mps:
        lo, hi = cl.stable_range_mps
        print(f"stable (linear, frame hold)  {lo:.3f} .. {hi:.3f} m/s")
    if held:
        print(f"held (nonlinear SIL)         {held[0]:.3f} .. {held[1]:.3f} m/s")
    lo, hi = gs.valid_range_mps
    print(f"valid (intersection)         {lo:.3f} .. {hi:.3f} m/s")
    if cl.min_damping_ratio is not None and not math.isnan(cl.min_damping_ratio):
        print(f"least damping    {cl.min_damping_ratio:.4f} at {cl.critical_speed_mps:.2f} m/s")
    print(f"content sha256   {gs.content_sha256}")
    print(f"root locus       {png}")
    return 0
