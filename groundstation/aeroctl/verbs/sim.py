"""``aeroctl sim``: run a scenario on the firmware host build against the simulated rig."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..cliutil import add_json_arg, add_model_arg, finite_float, output_dir, parse_number, print_json
from ..errors import UserError
from ..paths import BUILD_DIR
from ..simrun import PAPER_GAINS, Scenario, load_scenario, run_scenario


def _ic(text: str) -> tuple[float, float]:
    d = _keyvals("--ic", text, {"h": "h_m", "alpha": "alpha_rad", "alpha_deg": "alpha_rad"}, (), "coordinate")
    return d.get("h_m", 0.0), d.get("alpha_rad", 0.0)


def _keyvals(flag: str, text: str, keys: dict[str, str], required: tuple[str, ...], noun: str = "key") -> dict:
    """``k=v,k=v`` into ``{field: float}`` by ``keys`` (option key -> field); one-line errors
    (an unknown key is an unknown ``noun``)."""
    out: dict = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, sep, val = part.partition("=")
        key = key.strip()
        if sep and key not in keys:
            raise UserError(f"{flag}: unknown {noun} {key!r} ({', '.join(keys)})")
        if not sep:
            raise UserError(f"{flag}: want {','.join(k + '=...' for k in keys)}, got {part!r}")
        v = parse_number(val, f"{flag}: {key}")
        out[keys[key]] = math.radians(v) if key == "alpha_deg" else v
    missing = [k for k in required if keys[k] not in out]
    if missing:
        raise UserError(f"{flag}: {', '.join(k + '=' for k in missing)} required")
    return out


def _push(text: str) -> dict:
    return _keyvals(
        "--push",
        text,
        {"h": "h_m", "alpha": "alpha_rad", "alpha_deg": "alpha_rad", "at": "at_s", "for": "for_s", "ramp": "ramp_s"},
        ("at", "for"),
    )


def _impulse(text: str) -> dict:
    d = _keyvals(
        "--impulse", text, {"at": "t_s", "for": "duration_s", "force": "force_n", "moment": "moment_nm"}, ("at", "for")
    )
    if d["duration_s"] <= 0:
        raise UserError("--impulse: for= must be > 0 s")
    return d


def _profile(text: str) -> list:
    pts = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        t, sep, u = part.partition(":")
        try:
            pts.append([float(t), float(u)])
        except ValueError:
            raise UserError(f"--profile: want T:U pairs like 0:10,5:20, got {part!r}") from None
    if not pts:
        raise UserError("--profile: empty")
    return pts


def _excite(text: str, sc: Scenario) -> dict:
    """--excite prbs:AMP_DEG[:BIT_HZ] | chirp:AMP_DEG:F0:F1, over the whole run."""
    from ..flutter_campaign import Excitation

    kind, *vals = text.split(":")
    try:
        nums = [float(v) for v in vals]
    except ValueError:
        raise UserError(f"--excite: not a number in {text!r}") from None
    if kind == "prbs" and len(nums) in (1, 2):
        e = Excitation("prbs", nums[0], sc.duration_s, nums[1] if len(nums) == 2 else 20.0)
    elif kind == "chirp" and len(nums) == 3:
        e = Excitation("chirp", nums[0], sc.duration_s, f0_hz=nums[1], f1_hz=nums[2])
    else:
        raise UserError(f"--excite: want prbs:AMP_DEG[:BIT_HZ] or chirp:AMP_DEG:F0:F1, got {text!r}")
    e.duration_s = max(0.01, min(600.0, sc.duration_s - 0.1))
    e.validate(sc.tick_hz)
    return e.scenario_item(sc.tick_hz)


def register(sub) -> None:
    p = sub.add_parser(
        "sim",
        help="run a scenario: firmware host build against the simulated rig",
        description="Run the firmware (host build) against hostsim in lockstep, as fast as the "
        "CPU allows, then write a rerun recording (.rrd), paper-style PNGs and a verdict. "
        "Times are seconds after the wing is released from its initial condition. With "
        "--scenario, the file's values replace the defaults named below.",
    )
    add_model_arg(p, default=None, help_default="the scenario file's, else gains/models/nata-1997.toml")
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML file (flags below override it)")
    p.add_argument(
        "--gains", metavar="FILE", help=f"gain-set file (default {PAPER_GAINS.relative_to(PAPER_GAINS.parents[2])})"
    )
    p.add_argument("--speed", type=finite_float, metavar="U", help="constant airspeed [m/s] (default 16)")
    p.add_argument("--profile", metavar="T:U,...", help="airspeed profile, linear between breakpoints [s:m/s]")
    p.add_argument(
        "--ic",
        metavar="h=M,alpha=RAD",
        help="initial condition at release, h [m] and alpha [rad] (or alpha_deg) (default h=0.01)",
    )
    p.add_argument("--open-loop", action="store_true", help="never arm: the flap stays at neutral")
    p.add_argument(
        "--excite",
        metavar="SPEC",
        help="excite the flap from the release to the end: prbs:AMP_DEG[:BIT_HZ] or "
        "chirp:AMP_DEG:F0:F1 (armed runs only; for the uncontrolled wing arm the "
        "zero-feedback set, --gains gains/sets/openloop-1-13.toml)",
    )
    p.add_argument("--noise", metavar="NH,NA", help="encoder noise std dev [counts] (default 0,0)")
    p.add_argument(
        "--arm-at",
        type=finite_float,
        metavar="T",
        help="experiment A/C: a plain ARM at time T [s] (T > 0: into the growing motion; T <= 0, "
        "down to -1.3: armed while the wing is still held, before a --push/--impulse). Default "
        "(experiment B): arm on release, the firmware arms itself on the first tick the wing "
        "moves after the hold",
    )
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="h=M,alpha=RAD,at=S,for=S",
        help="experiment C: a hand pulls the wing to (h, alpha) from time at= over ramp= (0.3 s), "
        "holds it for= seconds, lets go (alpha_deg= also works; repeatable)",
    )
    p.add_argument(
        "--impulse",
        action="append",
        default=[],
        metavar="at=S,for=S,force=N,moment=NM",
        help="experiment C: a rectangular force [N, plunge, + down] and moment [N m, + nose up] pulse (repeatable)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="also run the same scenario open loop and plot both (the paper's figures)",
    )
    p.add_argument("--cam", choices=("linear", "nonlinear"), help="pitch cam (default linear)")
    p.add_argument(
        "--friction",
        choices=("none", "coulomb"),
        help="friction model (default coulomb, with the model file's magnitudes)",
    )
    p.add_argument("--duration", type=finite_float, metavar="S", help="simulated seconds (default 10)")
    p.add_argument(
        "--servo-hz",
        type=finite_float,
        metavar="F",
        help="servo PWM frame rate 50..333 Hz (default: the model file's [servo] pwm_frame_hz)",
    )
    p.add_argument("--numeric", choices=("float", "fixed"), help="firmware numeric build (default float)")
    p.add_argument(
        "--substeps", type=int, metavar="N", help="RK4 sub-steps per tick (default 1; 4 reproduces the older runs)"
    )
    p.add_argument(
        "--target", choices=("host", "qemu"), default="host", help="host build (default) or the STM32F4 ELF in QEMU"
    )
    p.add_argument("--out", metavar="DIR", default=str(BUILD_DIR / "sim"), help="output folder (default build/sim)")
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    add_json_arg(p)
    p.set_defaults(func=run)


def scenario_from_args(args) -> Scenario:
    """The scenario ``aeroctl sim`` runs: the ``--scenario`` file (else 16 m/s from a 10 mm
    plunge release), each option given replacing its value.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's arguments.

    Returns
    -------
    Scenario
        The scenario, validated.
    """
    sc = load_scenario(args.scenario) if args.scenario else Scenario(name="sim", speed_mps=16.0, ic_h_m=0.01)
    sc.model = args.model if args.model else sc.model
    if args.gains:
        sc.gains = args.gains
    if args.speed is not None:
        sc.speed_mps, sc.profile = args.speed, []
    if args.profile:
        sc.speed_mps, sc.profile = None, _profile(args.profile)
    if args.ic:
        sc.ic_h_m, sc.ic_alpha_rad = _ic(args.ic)
    if args.open_loop:
        sc.open_loop = True
    if args.noise:
        from .campaign import _noise

        sc.noise_counts = _noise(args.noise)
    if args.excite:
        sc.excite = [_excite(args.excite, sc)]
    if args.arm_at is not None:
        sc.arm_at_s = args.arm_at
    if args.push:
        sc.push = [_push(t) for t in args.push]
    if args.impulse:
        sc.faults = dict(sc.faults)
        sc.faults["impulse"] = list(sc.faults.get("impulse", [])) + [_impulse(t) for t in args.impulse]
    for attr, val in (
        ("cam", args.cam),
        ("friction", args.friction),
        ("duration_s", args.duration),
        ("servo_hz", args.servo_hz),
        ("numeric", args.numeric),
        ("substeps", args.substeps),
    ):
        if val is not None:
            setattr(sc, attr, val)
    sc.validate()
    return sc


def simulate(sc: Scenario, out: Path, compare: bool = False, rrd: bool = True, target: str = "host") -> dict:
    """Run a scenario (and optionally its open-loop twin); write .rrd and PNGs.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    out : Path
        The run folder (``run.bin``, ``response.png``, ``estimate.png``, ``run.rrd``).
    compare : bool
        Also run the scenario open loop (``out/open-loop``) and draw both.
    rrd : bool
        Write the rerun recording.
    target : str
        ``"host"`` (the firmware's host build) or ``"qemu"`` (the STM32 image in QEMU).

    Returns
    -------
    dict
        The classification of the run (verdict, settling time, maxima, trip), the open-loop
        twin's verdict with ``compare``, and ``files``: the paths written.
    """
    from ..plots import plot_estimates, plot_responses
    from ..rrd import write_run_rrd

    if not Path(sc.model).exists():
        raise UserError(f"model file {sc.model}: no such file")
    if target == "qemu":
        try:
            from ..target import run_qemu_scenario
        except ImportError:
            raise UserError("--target qemu is not available yet in this build") from None
        run, res = run_qemu_scenario(sc, out)
        for h in res.get("target", {}).get("hangs", []):
            print(
                f"aeroctl sim: warning: the emulation hung and was run again ({h}; see {out}/qemu-hang-*.txt)",
                file=sys.stderr,
            )
    else:
        run, res = run_scenario(sc, out)
    runs = {("uncontrolled" if sc.open_loop else "controlled"): run}
    files = {"run": str(out / "run.bin")}
    if compare and not sc.open_loop:
        import copy

        twin = copy.copy(sc)
        twin.open_loop = True
        twin.arm_at_s = None
        twin.name = sc.name + "-open-loop"
        # the twin on the same target as the controlled run (the ARM build in QEMU, or the host)
        ol_run, ol_res = (
            run_qemu_scenario(twin, out / "open-loop") if target == "qemu" else run_scenario(twin, out / "open-loop")
        )
        runs = {"uncontrolled": ol_run, "controlled": run}
        res["open_loop"] = {k: ol_res[k] for k in ("verdict", "max_abs_h_m", "max_abs_alpha_deg", "tripped")}
        files["open_loop_run"] = str(out / "open-loop" / "run.bin")
    where = sc.speed_mps if sc.speed_mps is not None else "profile"
    title = f"{sc.name}: U = {where} m/s, h0 = {sc.ic_h_m * 1e3:g} mm, α0 = {math.degrees(sc.ic_alpha_rad):g}°, cam {sc.cam}"
    plot_responses(runs, out / "response.png", title=title)
    files["response_png"] = str(out / "response.png")
    if not sc.open_loop:
        plot_estimates(run, out / "estimate.png", title=f"{sc.name}: Kalman observer, estimated vs true")
        files["estimate_png"] = str(out / "estimate.png")
    if rrd:
        write_run_rrd(run, out / "run.rrd", name=sc.name)
        files["rrd"] = str(out / "run.rrd")
    res["files"] = files
    return res


def run(args) -> int:
    sc = scenario_from_args(args)
    out = output_dir(args.out)
    res = simulate(sc, out, compare=args.compare, rrd=not args.no_rrd, target=args.target)
    if args.json:
        print_json(res)
        return 0
    t = res["tripped"]
    verdict = res["verdict"] + (f" ({t['reason']} at {t['time_s']:.3f} s)" if t else "")
    st = res["settling_time_s"]
    print(f"scenario      {sc.name}")
    print(f"verdict       {verdict}")
    print(f"settling      {'-' if st is None else f'{st:.2f} s'}")
    print(
        f"max |h|       {res['max_abs_h_m'] * 1e3:.2f} mm, max |alpha| {res['max_abs_alpha_deg']:.2f} deg, "
        f"max |flap| {res['max_abs_flap_deg']:.2f} deg"
    )
    if res["dominant_freq_hz"]:
        print(f"dominant      {res['dominant_freq_hz']:.3f} Hz")
    for m in res["runner_messages"]:
        print(f"firmware      {m}")
    for k, v in res["files"].items():
        print(f"{k:13} {v}")
    sys.stdout.flush()
    return 0
