"""``aeroctl identify``: frequencies, damping and friction from a recorded free vibration."""

from __future__ import annotations

from ..cliutil import add_json_arg, add_model_arg, finite_float, print_json
from ..identify import DAMPING_MODELS, identify, load_record, write_fragment
from ..model import load_model


def register(sub) -> None:
    p = sub.add_parser(
        "identify", help="natural frequencies, viscous damping and Coulomb friction of a free decay",
        description="Estimate from a free vibration (a run file of the runner, a run folder "
        "recorded on the rig by 'aeroctl log', or a CSV with t_s,h_m,alpha_rad columns; one "
        "axis restrained or both free) the natural frequencies, "
        "the viscous damping ratio by log decrement and the Coulomb friction from the linear "
        "amplitude decay (4F/k per cycle, k from --model), say which damping model fits better, "
        "and write the estimates as a model-file TOML fragment.")
    p.add_argument("run", metavar="RUN", help="run file (or its folder), 'aeroctl log' run folder, or CSV file")
    add_model_arg(p)
    p.add_argument("--damping-model", choices=DAMPING_MODELS, default="auto",
                   help="what to write: the better fit (auto, default), viscous only, Coulomb "
                   "only, or both (mixed); single-axis records for all but auto/viscous")
    p.add_argument("--min-amplitude", type=finite_float, default=10.0, metavar="COUNTS",
                   help="ignore half cycles smaller than this many encoder counts (default 10)")
    p.add_argument("--start", type=finite_float, default=None, metavar="S",
                   help="release time [s] (default: the largest displacement in the record)")
    p.add_argument("--truth", action="store_true",
                   help="run files: use the simulator's true h_m, alpha_rad instead of the "
                   "encoder measurements y_h_m, y_alpha_rad")
    p.add_argument("--out", metavar="FILE", help="write the estimates as a TOML fragment "
                   "([structure] damping keys, [friction] keys)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    rig = load_model(args.model)
    rec = load_record(args.run, use_truth=args.truth)
    res = identify(rec, rig, damping_model=args.damping_model,
                   min_amp_counts=args.min_amplitude, start_s=args.start)
    if args.out:
        write_fragment(res.fragment(), args.out, force=args.force)
    if args.json:
        d = res.to_json()
        d["model"] = args.model
        d["out"] = args.out
        print_json(d)
        return 0
    print(f"record           {rec.source} ({rec.columns})")
    if res.coupled is not None:
        c = res.coupled
        print("record kind      both axes free (two coupled modes)")
        for i in range(2):
            print(f"mode {i + 1}           {c.freqs_hz[i]:.4f} Hz, zeta {c.zetas[i]:.4f}")
        print(f"fit residual     exponential {c.rms_exponential:.3g}, linear "
              f"{c.rms_linear:.3g} counts RMS -> {c.better} fits better")
    else:
        (name, r), = res.axes.items()
        unit = "m" if name == "plunge" else "rad"
        funit = "N" if name == "plunge" else "N m"
        print(f"record kind      {name} free (other axis restrained)")
        print(f"frequency        {r.freq_hz:.4f} Hz over {r.n_half_cycles} half cycles")
        print(f"log decrement    {r.log_decrement:.4f} -> zeta {r.zeta:.4f}, c = {r.viscous:.5g}")
        print(f"linear decay     {r.amp_loss_per_cycle:.5g} {unit}/cycle -> F = {r.coulomb:.5g} {funit}")
        ex, li = r.fits["exponential"].rms, r.fits["linear"].rms
        print(f"fit residual     exponential {ex:.3g}, linear {li:.3g} {unit} RMS -> "
              f"{'viscous' if r.better == 'viscous' else 'Coulomb'} fits better")
    print(f"written model    {res.damping_model}")
    for k, v in res.estimates().items():
        print(f"  {k} = {v:.6g}")
    if args.out:
        print(f"fragment         {args.out}")
    return 0
