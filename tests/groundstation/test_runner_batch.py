"""The runner's batch mode: many scenarios in one process, metrics without run files,
the same verdicts as a recorded run; and the 1-sub-step default against the 4 it replaced."""

import json
import subprocess

import numpy as np
import pytest

from aeroctl.errors import UserError
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.simrun import RUNNERS, Scenario, run_batch, run_scenario

H20 = str(GAIN_SETS_DIR / "u19p06-h20.toml")
PAPER = str(GAIN_SETS_DIR / "paper-19p06.toml")

# One of each verdict the classifier knows (open loop above flutter, LCO with the cam, the
# paper set tripping from 10 mm, the normalised set decaying, a glitch trip).
CASES = [
    dict(name="ol16", speed_mps=16.0, ic_h_m=0.01, open_loop=True, duration_s=6.0),
    dict(name="lco15", speed_mps=15.0, ic_h_m=0.01, open_loop=True, cam="nonlinear", duration_s=8.0),
    dict(name="paper10", speed_mps=16.0, ic_h_m=0.01, gains=PAPER, duration_s=5.0),
    dict(name="h20", speed_mps=20.0, ic_h_m=0.01, gains=H20, cam="nonlinear", duration_s=6.0),
    dict(
        name="glitch",
        speed_mps=16.0,
        ic_h_m=0.005,
        gains=H20,
        duration_s=4.0,
        faults={"glitch": [{"channel": "alpha", "t_s": 1.0, "jump_counts": 400, "ticks": 0}]},
    ),
    dict(name="fixed", speed_mps=18.0, ic_h_m=0.008, gains=H20, numeric="fixed", duration_s=4.0),
]


def test_batch_gives_the_verdicts_and_figures_of_recorded_runs(tmp_path):
    scs = [Scenario(**c) for c in CASES]
    seen = []
    batch = run_batch(scs, on_result=lambda i, r: seen.append(i))
    assert sorted(seen) == list(range(len(scs)))
    verdicts = set()
    for sc, b in zip(scs, batch):
        _, ref = run_scenario(sc, tmp_path / sc.name)
        assert b["scenario"] == sc.name
        assert b["verdict"] == ref["verdict"], sc.name
        verdicts.add(b["verdict"])
        for key in ("max_abs_h_m", "max_abs_alpha_deg", "max_abs_flap_deg", "duration_s"):
            assert b[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-12), (sc.name, key)
        if ref["settling_time_s"] is None:
            assert b["settling_time_s"] is None
        else:
            assert b["settling_time_s"] == pytest.approx(ref["settling_time_s"], abs=1e-9)
        assert (b["tripped"] or {}).get("reason") == (ref["tripped"] or {}).get("reason")
        assert b["stall_reached"] == ref["stall_reached"] and b["stop_reached"] == ref["stop_reached"]
        if ref["dominant_freq_hz"] and b["verdict"] in ("lco", "diverged"):
            assert b["dominant_freq_hz"] == pytest.approx(ref["dominant_freq_hz"], rel=0.1)
    # the cases really cover the classifier's verdicts
    assert {"diverged", "lco", "tripped", "decayed"} <= verdicts


def test_batch_writes_no_run_file_and_runs_lines_in_order(tmp_path):
    exe = RUNNERS["float"]
    from aeroctl.rigcodegen import write_rig_files

    _, rig = write_rig_files(str(DEFAULT_MODEL), tmp_path)
    lines = "# two open-loop runs\n\n--name a --speed 12 --ic 0.01,0\n--name b --speed 16 --ic 0.01,0\n"
    (tmp_path / "b.txt").write_text(lines)
    r = subprocess.run(
        [
            str(exe),
            "--model",
            str(DEFAULT_MODEL),
            "--rig",
            str(rig),
            "--open-loop",
            "--duration",
            "2",
            "--batch",
            str(tmp_path / "b.txt"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    recs = [json.loads(x) for x in r.stdout.splitlines()]
    assert [(x["line"], x["name"]) for x in recs] == [(3, "a"), (4, "b")]
    assert all(x["ticks"] == 2000 for x in recs)
    assert not list(tmp_path.rglob("run.bin"))


@pytest.mark.parametrize(
    "line, message",
    [
        ("--speed abc", "line 2: error: --speed: not a finite number"),
        ("--speed 12 --out somewhere", "line 2: error: --batch: no --out"),
        ("--speed 12 --batch x", "line 2: error: --batch: give it once"),
    ],
)
def test_a_bad_batch_line_stops_the_batch_before_anything_runs(tmp_path, line, message):
    from aeroctl.rigcodegen import write_rig_files

    _, rig = write_rig_files(str(DEFAULT_MODEL), tmp_path)
    (tmp_path / "b.txt").write_text("--speed 12 --ic 0.01,0\n" + line + "\n")
    r = subprocess.run(
        [
            str(RUNNERS["float"]),
            "--model",
            str(DEFAULT_MODEL),
            "--rig",
            str(rig),
            "--open-loop",
            "--duration",
            "1",
            "--batch",
            str(tmp_path / "b.txt"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stdout == ""  # line 1 did not run
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_run_batch_refuses_a_bad_scenario_with_one_line():
    with pytest.raises(UserError, match="airspeed"):
        run_batch([Scenario(speed_mps=99.0, open_loop=True)])


def _states(tmp_path, name, substeps, **kw):
    sc = Scenario(name=name, substeps=substeps, **kw)
    run, _ = run_scenario(sc, tmp_path / name)
    return np.asarray(run["h_m"]), np.asarray(run["alpha_rad"])


def test_one_substep_agrees_with_four_far_below_a_count_while_the_motion_is_above_one(tmp_path):
    """The default changed from 4 RK4 sub-steps per tick to 1. While the wing moves
    by more than an encoder count the two agree to a tiny fraction of a count; once the closed
    loop hunts inside one count the trajectory is chaotic (a 1e-13 m change of the release
    moves it by a count too, bench/README.md), so the comparison stops there."""
    kw = dict(speed_mps=20.0, ic_h_m=0.01, gains=H20, cam="nonlinear", duration_s=3.0)
    h1, a1 = _states(tmp_path, "one", 1, **kw)
    h4, a4 = _states(tmp_path, "four", 4, **kw)
    # the release (10 mm) decays to a few counts within these 3 s: the whole transient
    assert np.max(np.abs(h4[-500:])) < 5e-5 < np.max(np.abs(h4[:500]))
    assert np.max(np.abs(h1 - h4)) < 1e-3 * 1e-5  # < 0.001 count
    assert np.max(np.abs(a1 - a4)) < 1e-3 * 2 * np.pi / 1e4


def test_friction_reversals_are_resolved_as_with_four_substeps(tmp_path):
    """With Coulomb friction a tick holding a reversal or a stick is redone with 4 sub-steps:
    the free decay matches the 4-sub-step run (to well under a count)."""
    text = DEFAULT_MODEL.read_text()
    text = text.replace("plunge_coulomb_n = 0.0", "plunge_coulomb_n = 0.3").replace(
        "pitch_coulomb_nm = 0.0", "pitch_coulomb_nm = 0.002"
    )
    assert "plunge_coulomb_n = 0.3" in text
    model = tmp_path / "friction.toml"
    model.write_text(text)
    kw = dict(model=str(model), speed_mps=8.0, ic_h_m=0.01, open_loop=True, duration_s=6.0)
    h1, a1 = _states(tmp_path, "f1", 1, **kw)
    h4, a4 = _states(tmp_path, "f4", 4, **kw)
    assert np.max(np.abs(h1 - h4)) < 0.1 * 1e-5
    assert np.max(np.abs(a1 - a4)) < 0.1 * 2 * np.pi / 1e4


def _together_and_alone(tmp_path, lines) -> list[dict]:
    """The figures of ``lines`` run as one batch, each checked equal (but its line number) to
    the line run in a process of its own."""

    def batch(text):
        bf = tmp_path / "b.txt"
        bf.write_text(text)
        r = subprocess.run([str(RUNNERS["float"]), "--batch", str(bf)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        return [json.loads(x) for x in r.stdout.splitlines() if x.strip()]

    together = batch("".join(ln + "\n" for ln in lines))
    alone = [batch(ln + "\n")[0] for ln in lines]
    for t, a in zip(together, alone):
        t.pop("line"), a.pop("line")
        assert t == a
    return together


@pytest.mark.parametrize("form", ["toml", "runner"])
def test_a_batch_line_flies_as_it_would_alone_whatever_files_came_before(tmp_path, form):
    # The runner parses a file once per process (gainfile.cpp, rig_model.cpp: by its bytes):
    # lines alternating between two sets, a third path holding the first set's bytes and a
    # second model file each give, bit for bit, what the line gives in a process of its own.
    from aeroctl.gainset import load_gainset
    from aeroctl.rigcodegen import write_rig_files
    from aeroctl.simrun import write_runner_gains, write_runner_model

    rig = write_rig_files(DEFAULT_MODEL, tmp_path)[1]
    files = {}
    for key, src in (("a", H20), ("b", PAPER), ("a2", H20)):
        files[key] = tmp_path / f"{key}.{form}"
        if form == "toml":
            files[key].write_bytes(open(src, "rb").read())
        else:
            write_runner_gains(load_gainset(src), files[key])
    models = {}
    for key, text in (
        ("m", DEFAULT_MODEL.read_text()),
        ("m2", DEFAULT_MODEL.read_text().replace("= 0.065 ", "= 0.066 ")),
    ):
        p = tmp_path / f"{key}.toml"
        p.write_text(text)
        models[key] = p if form == "toml" else write_runner_model(p, tmp_path / f"{key}.bin")
    order = [("a", "m"), ("b", "m"), ("a", "m2"), ("a2", "m"), ("b", "m2"), ("a", "m")]
    lines = [
        f"--name l{i} --model {models[m]} --rig {rig} --gains {files[g]} --speed 17 --ic 0.01,0 --duration 1.5"
        for i, (g, m) in enumerate(order)
    ]

    together = _together_and_alone(tmp_path, lines)
    # and the lines really differ where their files do (the names apart)
    figs = [{k: v for k, v in t.items() if k != "name"} for t in together]
    assert figs[0] != figs[1] and figs[0] != figs[2] and figs[0] == figs[3] == figs[5]


def test_an_injected_overrun_stays_in_its_own_batch_line(tmp_path):
    # The host board kept injected overruns across scenarios: a batch line after one with
    # --overrun tripped at that line's time, though alone it decays.
    from aeroctl.rigcodegen import write_rig_files

    rig = write_rig_files(DEFAULT_MODEL, tmp_path)[1]
    common = f"--model {DEFAULT_MODEL} --rig {rig} --gains {H20} --speed 17 --ic 0.01,0 --duration 3"
    lines = [f"--name a {common} --overrun 1:50", f"--name b {common}", f"--name c {common} --overrun 2:50"]

    together = _together_and_alone(tmp_path, lines)
    assert together[0]["tripped"] and together[2]["tripped"] and not together[1]["tripped"]
