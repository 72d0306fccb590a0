"""``aeroctl identify``: frequencies, damping and friction from a recorded free vibration."""

from __future__ import annotations

from ..cliutil import add_json_arg, add_model_arg, finite_float, print_json
import sys

from ..errors import UserError

# aeroctl.identify.DAMPING_MODELS and aeroctl.ident_aero.MIN_AIRSPEED_MPS (those modules import
# scipy: only run() loads them, so `aeroctl identify --help` starts fast; a test holds them equal)
DAMPING_MODELS = ("auto", "viscous", "coulomb", "mixed")
MIN_AIRSPEED_MPS = 0.5


def register(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="structural parameters at zero wind, aeroelastic modes at airspeed",
        description="At zero wind: estimate from a free vibration (a run file of the runner, a run folder "
        "recorded on the rig by 'aeroctl log', or a CSV with t_s,h_m,alpha_rad columns; one "
        "axis restrained or both free) the natural frequencies, "
        "the viscous damping ratio by log decrement and the Coulomb friction from the linear "
        "amplitude decay (4F/k per cycle, k from --model), say which damping model fits better, "
        "and write the estimates as a model-file TOML fragment. At airspeed the aerodynamic "
        "damping would be counted as structural, so the record's aeroelastic modes are "
        "identified instead (frequency and damping with 95 % intervals; see --method).",
    )
    p.add_argument("run", metavar="RUN", help="run file (or its folder), 'aeroctl log' run folder, or CSV file")
    add_model_arg(p)
    p.add_argument(
        "--damping-model",
        choices=DAMPING_MODELS,
        default="auto",
        help="what to write: the better fit (auto, default), viscous only, Coulomb "
        "only, or both (mixed); single-axis records for all but auto/viscous",
    )
    p.add_argument(
        "--min-amplitude",
        type=finite_float,
        default=10.0,
        metavar="COUNTS",
        help="ignore half cycles smaller than this many encoder counts (default 10)",
    )
    p.add_argument(
        "--start",
        type=finite_float,
        default=None,
        metavar="S",
        help="release time [s] (default: the largest displacement in the record)",
    )
    p.add_argument(
        "--truth",
        action="store_true",
        help="run files: use the simulator's true h_m, alpha_rad instead of the "
        "encoder measurements y_h_m, y_alpha_rad",
    )
    p.add_argument(
        "--method",
        choices=("auto", "structural", "aero"),
        default="auto",
        help="structural: the free-decay fit of the structure (zero wind); aero: the "
        "aeroelastic modes at airspeed (subspace identification, PO-MOESP, from an "
        "excited run or a free decay); auto (default): aero when the record is at "
        f"{MIN_AIRSPEED_MPS:g} m/s or more, else structural",
    )
    p.add_argument(
        "--airspeed",
        type=finite_float,
        default=None,
        metavar="U",
        help="airspeed of the record [m/s] (default: the run's own; CSV files and "
        "rig runs not recorded by 'aeroctl campaign' are taken as zero wind)",
    )
    p.add_argument("--gains", metavar="FILE", help="aero on a rig run: the gain set flown")
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the estimates as a TOML fragment ([structure] damping keys, [friction] keys)",
    )
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ident_aero import record_airspeed
    from ..identify import identify, load_record, write_fragment
    from ..model import load_model

    rig = load_model(args.model)
    U = args.airspeed if args.airspeed is not None else record_airspeed(args.run)
    if U is not None and not 0 <= U <= 60:
        raise UserError(f"--airspeed must be in [0, 60] m/s, got {U}")
    method = args.method
    if method == "auto":
        method = "aero" if U is not None and U >= MIN_AIRSPEED_MPS else "structural"
    if method == "aero":
        return _run_aero(args, rig, U)
    if U is not None and U >= MIN_AIRSPEED_MPS:
        sys.stderr.write(
            f"aeroctl identify: warning: structural fit asked for at {U:.2f} m/s: "
            "the aerodynamic damping is counted as structural and the frequencies "
            "are the aeroelastic ones (use a zero-wind record, or --method aero)\n"
        )
    rec = load_record(args.run, use_truth=args.truth)
    res = identify(rec, rig, damping_model=args.damping_model, min_amp_counts=args.min_amplitude, start_s=args.start)
    if args.out:
        write_fragment(res.fragment(), args.out, force=args.force)
    zero = U is None or U < MIN_AIRSPEED_MPS
    did = "structural free-decay fit" + (
        " (zero wind)"
        if U is not None and zero
        else " (airspeed not recorded: taken as zero wind)"
        if U is None
        else f" at {U:.2f} m/s"
    )
    if args.json:
        d = res.to_json()
        d["model"] = args.model
        d["out"] = args.out
        d["method"] = "structural"
        d["airspeed_mps"] = U
        d["did"] = did
        print_json(d)
        return 0
    print(f"method           {did}")
    print(f"record           {rec.source} ({rec.columns})")
    if res.coupled is not None:
        c = res.coupled
        print("record kind      both axes free (two coupled modes)")
        for i in range(2):
            print(f"mode {i + 1}           {c.freqs_hz[i]:.4f} Hz, zeta {c.zetas[i]:.4f}")
        print(
            f"fit residual     exponential {c.rms_exponential:.3g}, linear "
            f"{c.rms_linear:.3g} counts RMS -> {c.better} fits better"
        )
    else:
        ((name, r),) = res.axes.items()
        unit = "m" if name == "plunge" else "rad"
        funit = "N" if name == "plunge" else "N m"
        print(f"record kind      {name} free (other axis restrained)")
        print(f"frequency        {r.freq_hz:.4f} Hz over {r.n_half_cycles} half cycles")
        print(f"log decrement    {r.log_decrement:.4f} -> zeta {r.zeta:.4f}, c = {r.viscous:.5g}")
        print(f"linear decay     {r.amp_loss_per_cycle:.5g} {unit}/cycle -> F = {r.coulomb:.5g} {funit}")
        ex, li = r.fits["exponential"].rms, r.fits["linear"].rms
        print(
            f"fit residual     exponential {ex:.3g}, linear {li:.3g} {unit} RMS -> "
            f"{'viscous' if r.better == 'viscous' else 'Coulomb'} fits better"
        )
    print(f"written model    {res.damping_model}")
    for k, v in res.estimates().items():
        print(f"  {k} = {v:.6g}")
    if args.out:
        print(f"fragment         {args.out}")
    return 0


def _run_aero(args, rig, U) -> int:
    """The aeroelastic modes of one record at airspeed (no model-file fragment: the aerodynamic
    damping is not a parameter of the structure)."""
    from ..ident_aero import identify_aero, load_io_record

    if args.out:
        raise UserError(
            "--out writes structural estimates; at airspeed there are none "
            "(the modes are aeroelastic): drop --out, or give a zero-wind record"
        )
    if args.truth:
        raise UserError("--truth applies to the structural fit only")
    rec = load_io_record(args.run, airspeed_mps=U, gains=args.gains)
    res = identify_aero(rec, rig.rho)
    did = f"aeroelastic modes at {rec.airspeed_mps:.2f} m/s: {res.method}"
    if args.json:
        d = res.to_json()
        d.update(method="aero", did=did, model=args.model)
        print_json(d)
        return 0
    print(f"method           {did}")
    print(f"record           {rec.source}")
    for i, m in enumerate(res.modes, 1):
        ci = f" [{m.freq_ci_hz[0]:.4f}, {m.freq_ci_hz[1]:.4f}]" if m.freq_ci_hz else ""
        zi = f" [{m.zeta_ci[0]:.4f}, {m.zeta_ci[1]:.4f}]" if m.zeta_ci else " (no interval)"
        print(f"mode {i}           {m.freq_hz:.4f} Hz{ci}, zeta {m.zeta:.4f}{zi}")
    for n in res.notes:
        print(f"note             {n}")
    return 0
