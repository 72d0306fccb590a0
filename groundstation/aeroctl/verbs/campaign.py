"""``aeroctl campaign``: step the airspeed up, excite, identify, predict, stop before the edge."""

from __future__ import annotations

from pathlib import Path

from ..cliutil import add_model_arg, finite_float, number_type, output_dir, parse_pair, print_json
from ..errors import UserError
from ..paths import BUILD_DIR, REPO_ROOT
from .margin import add_ident_args


def _noise(text: str) -> tuple[float, float]:
    return parse_pair(text, "--noise", ",", "NH,NA counts", 0.0, 100.0)


def register(sub) -> None:
    from ..flutter_campaign import OPEN_LOOP_GAINS

    p = sub.add_parser(
        "campaign",
        help="flutter-test campaign: excite at rising airspeeds, predict, stop in time",
        description="At each airspeed of --speeds: excite the wing through the flap, log the run, "
        "identify its aeroelastic modes and print the updated prediction (as 'aeroctl margin': "
        "the flutter speed open loop, the top of the held range with the controller armed). "
        "Before each next airspeed it stops if the predicted margin 1 - U_next / U_low "
        "(U_low: the lower end of the predicted band) is below --min-margin, and it stops when "
        "a run trips. The firmware excites only while armed: open loop it arms the "
        f"zero-feedback set {OPEN_LOOP_GAINS.relative_to(REPO_ROOT)} (K = 0; it covers up to "
        "the model's flutter speed); give --gains to fly the controller. --target sim runs the "
        "firmware host build against the simulator ('aeroctl sim', encoder noise on); --target "
        "rig talks to the rig through 'aeroctl bridge', asking the operator to set the tunnel "
        "before each step.",
    )
    p.add_argument(
        "--speeds",
        required=True,
        metavar="LIST",
        help="airspeeds [m/s], start:stop:step or a comma list, increasing (e.g. 6:14:2)",
    )
    p.add_argument(
        "--excite", choices=("prbs", "chirp"), default="prbs", help="excitation through the flap (default prbs)"
    )
    p.add_argument(
        "--amplitude-deg",
        type=finite_float,
        default=None,
        metavar="DEG",
        help="flap amplitude [deg] (default 3 open loop, 1 with the controller: "
        "more saturates its servo rate near the top of the range)",
    )
    p.add_argument(
        "--duration",
        type=finite_float,
        default=None,
        metavar="S",
        help="excitation per step [s] (default 30 open loop, 60 with the controller, "
        "whose damped modes need the longer record)",
    )
    p.add_argument("--bit-hz", type=finite_float, default=20.0, metavar="HZ", help="PRBS bit rate (20)")
    p.add_argument("--f0", type=finite_float, default=0.5, metavar="HZ", help="chirp start [Hz] (0.5)")
    p.add_argument("--f1", type=finite_float, default=8.0, metavar="HZ", help="chirp end [Hz] (8)")
    p.add_argument(
        "--gains", metavar="FILE", default=None, help="gain set to arm (default: the zero-feedback set, open loop)"
    )
    p.add_argument(
        "--min-margin",
        type=number_type(float, 0, 1),
        default=0.10,
        metavar="FRAC",
        help="stop when the next speed's predicted margin is below this (default 0.10)",
    )
    p.add_argument(
        "--target", choices=("sim", "rig"), default="sim", help="simulator (default) or the rig through the bridge"
    )
    p.add_argument(
        "--noise",
        default="1,1",
        metavar="NH,NA",
        help="sim: encoder noise std dev [counts] (default 1,1; quantisation is always on)",
    )
    p.add_argument("--seed", type=number_type(int, 0, 2**31), default=1, help="sim: noise seed (1)")
    p.add_argument(
        "--yes", action="store_true", help="rig: do not wait for Enter before each step (the tunnel follows by itself)"
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=str(BUILD_DIR / "campaign"),
        help="folder for the runs, campaign.json and campaign.png (default build/campaign)",
    )
    add_model_arg(p)
    add_ident_args(p)
    from ..ops.common import add_link_args

    add_link_args(p)  # with --json
    p.set_defaults(func=run)


def run(args) -> int:
    from ..flutter_campaign import OPEN_LOOP_GAINS, Excitation, RigStepper, SimStepper, parse_speed_list, run_campaign
    from ..gainset import load_gainset
    from ..model import load_model

    if args.target == "rig" and args.port:
        raise UserError(
            "--target rig talks through 'aeroctl bridge' (each step is recorded "
            "from the bus by 'aeroctl log'): drop --port and start the bridge"
        )
    speeds = parse_speed_list(args.speeds)
    gains = args.gains or str(OPEN_LOOP_GAINS)
    gs = load_gainset(gains)
    closed = any(any(e.K) for e in gs.entries)
    amp = args.amplitude_deg if args.amplitude_deg is not None else (1.0 if closed else 3.0)
    dur = args.duration if args.duration is not None else (60.0 if closed else 30.0)
    exc = Excitation(args.excite, amp, dur, args.bit_hz, args.f0, args.f1, args.seed or 1)
    exc.validate(gs.tick_hz)
    uncovered = [u for u in speeds if gs.entry_for(u) is None]
    if uncovered:
        lo, hi = gs.valid_range_mps
        raise UserError(
            f"--speeds: gain set {gs.name} covers {lo:g}..{hi:g} m/s, not "
            f"{', '.join(f'{u:g}' for u in uncovered)} (the firmware would refuse to arm)"
        )
    rig = load_model(args.model)
    out = output_dir(args.out)
    if args.target == "sim":
        stepper = SimStepper(gains, args.model, _noise(args.noise), args.seed)
    else:
        stepper = RigStepper(gains, args, ask=(lambda _msg: None) if args.yes else input)
    lines = []
    say = lines.append if args.json else (lambda s: print(s, flush=True))
    res = run_campaign(
        stepper, speeds, exc, Path(out), rig.rho, args.min_margin, args.order, args.segments, say=say, gains_file=gains
    )
    if args.json:
        d = res.to_json()
        d["log"] = lines
        print_json(d)
        return 0
    print(f"campaign         {res.stopped}; {len(res.steps)} step(s), {out / 'campaign.json'}")
    if res.png:
        print(f"plot             {res.png}")
    return 0
