"""``aeroctl margin``: predict the flutter speed (or the top of the held range) from subcritical runs."""

from __future__ import annotations

from pathlib import Path

from ..cliutil import add_json_arg, add_model_arg, finite_float, number_type, output_dir, print_json
from ..errors import UserError
from ..paths import BUILD_DIR


def add_ident_args(p) -> None:
    """Options of the modal identification, shared with ``aeroctl campaign``: ``--order`` and
    ``--segments``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The verb's parser.
    """
    p.add_argument(
        "--order",
        type=number_type(int, 2, 40),
        default=None,
        metavar="N",
        help="PO-MOESP model order (default 8 open loop, 12 closed loop)",
    )
    p.add_argument(
        "--segments",
        type=number_type(int, 3, 20),
        default=4,
        metavar="M",
        help="batch-mean segments for the 95 %% intervals (default 4)",
    )


def register(sub) -> None:
    p = sub.add_parser(
        "margin",
        help="predict the flutter speed from runs at subcritical airspeeds",
        description="Identify the aeroelastic modes of each run (subspace identification, "
        "PO-MOESP, with 95 % batch-mean intervals), compute the Zimmerman-Weissenburger flutter "
        "margin of the two modes (open loop) and the damping of the critical mode, fit both "
        "against dynamic pressure and extrapolate to zero: the flutter speed, or with the "
        "controller armed the airspeed where the controlled rig loses stability (the top of "
        "its held range), with a band. Writes a flutter-test PNG.",
    )
    p.add_argument(
        "runs",
        metavar="RUN",
        nargs="+",
        help="run files or folders at increasing subcritical airspeeds (aeroctl sim "
        "runs with --excite, or rig runs recorded by 'aeroctl campaign')",
    )
    add_model_arg(p)
    add_ident_args(p)
    p.add_argument(
        "--gains", metavar="FILE", help="rig runs: the gain set flown (default: noted by 'aeroctl campaign')"
    )
    p.add_argument(
        "--png",
        metavar="FILE",
        default=str(BUILD_DIR / "margin" / "margin.png"),
        help="plot to write (default build/margin/margin.png)",
    )
    add_json_arg(p)
    p.set_defaults(func=run)


def identify_runs(paths, rho: float, order=None, segments: int = 4, gains=None) -> list:
    """Identify the aeroelastic modes of each run for a margin prediction.

    Parameters
    ----------
    paths : list of str
        Run files or folders.
    rho : float
        Air density [kg/m^3].
    order : int or None
        PO-MOESP model order (None: the default for open or closed loop).
    segments : int
        Batch-means segments for the intervals.
    gains : str or None
        Rig runs: the gain set flown.

    Returns
    -------
    list of aeroctl.ident_aero.AeroIdentification
        One per run; a :class:`UserError` for a run armed but never excited, or at zero wind.
    """
    from ..ident_aero import identify_aero, load_io_record

    out = []
    for r in paths:
        rec = load_io_record(r, gains=gains)
        if not rec.excited and rec.armed:
            raise UserError(f"{r}: armed but never excited: nothing to identify (excite the flap)")
        if rec.airspeed_mps < 0.5:
            raise UserError(
                f"{r}: at zero wind ({rec.airspeed_mps:.2f} m/s): no aeroelastic "
                "trend to extrapolate (use 'aeroctl identify' for the structure)"
            )
        out.append(identify_aero(rec, rho, order=order, segments=segments))
    return out


def report_lines(res) -> list[str]:
    """The prediction as text: per predictor its speed and band, then the prediction.

    Parameters
    ----------
    res : aeroctl.margin.MarginResult
        What :func:`aeroctl.margin.predict` found.

    Returns
    -------
    list of str
        One line per predictor and a last line with the predicted speed (or ``none yet``).
    """
    what = "top of held range" if res.closed_loop else "flutter speed"
    lines = []
    for p in (res.zw, res.damping):
        if p is None:
            continue
        tag = "Zimmerman-Weissenburger" if p.predictor.startswith("zim") else "damping trend"
        if p.speed_mps is None:
            lines.append(f"{tag:24} no prediction: {p.note}")
            continue
        band = f", band {p.band_mps[0]:.2f}..{p.band_mps[1]:.2f}" if p.band_mps else ""
        lines.append(
            f"{tag:24} {p.speed_mps:.2f} m/s{band} (fit degree {p.degree} in q)" + (f"; {p.note}" if p.note else "")
        )
    if res.speed_mps is not None:
        band = f" ({res.band_mps[0]:.2f}..{res.band_mps[1]:.2f})" if res.band_mps else ""
        src = "Zimmerman-Weissenburger margin" if res.primary.startswith("zim") else "damping trend"
        lines.append(f"predicted {what:17} {res.speed_mps:.2f} m/s{band} from the {src}")
    else:
        lines.append(f"predicted {what:17} none yet")
    return lines


def run(args) -> int:
    from ..margin import plot_margin, predict
    from ..model import load_model

    rig = load_model(args.model)
    idents = identify_runs(args.runs, rig.rho, args.order, args.segments, args.gains)
    res = predict(idents, rig.rho)
    png = Path(args.png)
    if png.suffix.lower() != ".png":
        raise UserError(f"--png {args.png}: must end in .png")
    output_dir(str(png.parent))
    plot_margin(idents, res, rig.rho, png)
    if args.json:
        d = res.to_json()
        d["identification"] = [i.to_json() for i in idents]
        d["png"] = str(png)
        print_json(d)
        return 0
    for i in idents:
        modes = ", ".join(
            f"{m.freq_hz:.3f} Hz ζ {m.zeta:.4f}" + (f" [{m.zeta_ci[0]:.4f}, {m.zeta_ci[1]:.4f}]" if m.zeta_ci else "")
            for m in i.modes
        )
        print(f"U {i.airspeed_mps:6.2f} m/s  q {i.dynamic_pressure_pa:7.1f} Pa  {modes}")
    for ln in report_lines(res) + res.notes:
        print(ln)
    print(f"method           {idents[0].method}")
    print(f"plot             {png}")
    return 0


__all__ = ["register", "run", "identify_runs", "report_lines", "add_ident_args", "finite_float"]
