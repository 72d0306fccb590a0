"""``aeroctl showcase``: the paper's scenarios on the firmware host build (what ``make sim`` runs)."""

from __future__ import annotations

import sys
import time

from ..cliutil import add_json_arg, output_dir, print_json
from ..paths import BUILD_DIR
from ..plots import plot_estimates, plot_experiment, plot_responses
from ..rrd import write_run_rrd
from ..simrun import PAPER_GAINS, SCHEDULE_GAINS, Scenario, run_scenario


def showcase_scenarios() -> list[Scenario]:
    """The showcase scenarios.

    16 m/s (just above flutter) from a 10 mm plunge release, uncontrolled and controlled (the
    committed schedule, the set the firmware flies); the paper's own gains from 5 and 10 mm; the
    paper's 31.4 m/s release (twice the flutter speed, h = -7 mm, alpha = -0.0875 rad); the
    nonlinear cam's limit cycle with and without control; and the paper's three experiments.

    Returns
    -------
    list of Scenario
    """
    base = dict(speed_mps=16.0, ic_h_m=0.01, duration_s=10.0)
    return [
        Scenario(name="16mps-uncontrolled", open_loop=True, **base),
        Scenario(name="16mps-controlled", gains=str(SCHEDULE_GAINS), **base),
        Scenario(name="16mps-paper-gains-5mm", gains=str(PAPER_GAINS), speed_mps=16.0, ic_h_m=0.005, duration_s=10.0),
        Scenario(name="16mps-paper-gains-10mm", gains=str(PAPER_GAINS), **base),
        Scenario(
            name="31mps-paper-release",
            gains=str(SCHEDULE_GAINS),
            speed_mps=31.4,
            ic_h_m=-0.007,
            ic_alpha_rad=-0.0875,
            duration_s=5.0,
        ),
        Scenario(
            name="15mps-cam-uncontrolled", open_loop=True, cam="nonlinear", speed_mps=15.0, ic_h_m=0.01, duration_s=20.0
        ),
        Scenario(
            name="15mps-cam-controlled",
            gains=str(SCHEDULE_GAINS),
            cam="nonlinear",
            speed_mps=15.0,
            ic_h_m=0.01,
            duration_s=20.0,
        ),
        # the paper's three experiments (groundstation/README.md): A, control switched on into
        # the limit cycle; B is 16mps-controlled (armed by the release); C, armed at rest, then
        # a hand pushes and holds the wing, lets go, and a kick
        Scenario(
            name="15mps-cam-arm-into-lco",
            gains=str(SCHEDULE_GAINS),
            cam="nonlinear",
            speed_mps=15.0,
            ic_h_m=0.01,
            duration_s=16.0,
            arm_at_s=8.0,
        ),
        Scenario(
            name="16mps-armed-push-and-kick",
            gains=str(SCHEDULE_GAINS),
            **dict(base, ic_h_m=0.0),
            arm_at_s=-0.5,
            push=[{"h_m": 0.01, "alpha_rad": 0.0175, "at_s": 1.0, "for_s": 2.0}],
            faults={"impulse": [{"t_s": 6.5, "duration_s": 0.02, "force_n": 20.0, "moment_nm": 0.0}]},
        ),
    ]


def register(sub) -> None:
    p = sub.add_parser(
        "showcase",
        help="run the paper's showcase scenarios (what `make sim` runs)",
        description="Run the paper's scenarios on the firmware host build against hostsim: "
        "16 m/s from a 10 mm plunge release uncontrolled and controlled (the committed schedule, "
        "schedule-servo-1-37), the paper's own gain set from 5 mm and from 10 mm, the paper's 31.4 m/s release "
        "(h -7 mm, alpha -0.0875 rad) under the schedule, the nonlinear pitch cam's limit cycle with and without control, "
        "and the paper's three experiments (A: control on into the limit cycle, B: armed by the release, C: armed "
        "before a push and a kick), one figure each. Prints a summary table and where the rerun recordings and PNGs are.",
    )
    p.add_argument(
        "--out", metavar="DIR", default=str(BUILD_DIR / "showcase"), help="output folder (default build/showcase)"
    )
    add_json_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    out = output_dir(args.out)
    t0 = time.monotonic()
    runs, results = {}, []
    for sc in showcase_scenarios():
        d = out / sc.name
        run_, res = run_scenario(sc, d)
        write_run_rrd(run_, d / "run.rrd", name=sc.name)
        res["files"] = {"run": str(d / "run.bin"), "rrd": str(d / "run.rrd")}
        if not sc.open_loop:
            plot_estimates(run_, d / "estimate.png", title=f"{sc.name}: Kalman observer, estimated vs true")
            res["files"]["estimate_png"] = str(d / "estimate.png")
        runs[sc.name] = run_
        results.append(res)
    figs = {
        "fig_16mps.png": (
            {"uncontrolled": runs["16mps-uncontrolled"], "controlled": runs["16mps-controlled"]},
            "16 m/s, 10 mm plunge release: uncontrolled vs controlled (schedule-servo-1-37)",
        ),
        "fig_31mps.png": (
            {"controlled (schedule-servo-1-37)": runs["31mps-paper-release"]},
            "31.4 m/s (2x flutter speed), release from h = -7 mm, alpha = -5 deg",
        ),
        "fig_paper_gains.png": (
            {"controlled 5 mm": runs["16mps-paper-gains-5mm"], "controlled 10 mm": runs["16mps-paper-gains-10mm"]},
            "16 m/s with the paper's gain set: 5 mm decays, 10 mm saturates the servo and trips",
        ),
        "fig_cam_lco.png": (
            {"uncontrolled": runs["15mps-cam-uncontrolled"], "controlled": runs["15mps-cam-controlled"]},
            "15 m/s, nonlinear pitch cam: limit cycle uncontrolled, suppressed by control",
        ),
    }
    for name, (rs, title) in figs.items():
        plot_responses(rs, out / name, title=title)
    exps = {
        "fig_exp_a_lco.png": (
            runs["15mps-cam-arm-into-lco"],
            (),
            "A: 15 m/s, nonlinear cam: control switched on at 8 s into the limit cycle",
        ),
        "fig_exp_b_release.png": (
            runs["16mps-controlled"],
            (),
            "B: 16 m/s, 10 mm release: armed by the release (arm on release)",
        ),
        "fig_exp_c_push.png": (
            runs["16mps-armed-push-and-kick"],
            (("hand: push to 10 mm, 1°, hold", 1.0, 3.3), ("kick 20 N, 20 ms", 6.5, 6.52)),
            "C: 16 m/s, armed at rest; a hand pushes, holds, lets go; then a kick",
        ),
    }
    for name, (r, dist, title) in exps.items():
        plot_experiment(r, out / name, title=title, disturbances=dist)
    figs.update({k: (None, v[2]) for k, v in exps.items()})
    wall = time.monotonic() - t0
    if args.json:
        print_json({"scenarios": results, "figures": [str(out / n) for n in figs], "wall_s": wall})
        return 0
    print(
        f"{'scenario':26} {'verdict':22} {'settle s':>8} {'max|h| mm':>9} {'max|a| deg':>10} "
        f"{'max|b| deg':>10} {'freq Hz':>7}"
    )
    for r in results:
        v = r["verdict"] + (f" ({r['tripped']['reason']})" if r["tripped"] else "")
        st = "-" if r["settling_time_s"] is None else f"{r['settling_time_s']:.2f}"
        fq = "-" if r["dominant_freq_hz"] is None else f"{r['dominant_freq_hz']:.2f}"
        print(
            f"{r['scenario']:26} {v:22} {st:>8} {r['max_abs_h_m'] * 1e3:9.2f} "
            f"{r['max_abs_alpha_deg']:10.2f} {r['max_abs_flap_deg']:10.2f} {fq:>7}"
        )
    print(f"\n{len(results)} scenarios in {wall:.1f} s wall. Figures:")
    for n in figs:
        print(f"  {out / n}")
    print(f"Rerun recordings: {out}/<scenario>/run.rrd  (view with: .venv/bin/rerun {out}/16mps-controlled/run.rrd)")
    sys.stdout.flush()
    return 0
