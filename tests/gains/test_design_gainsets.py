"""The committed gain sets: stable intervals, schedule coverage, quantised check, CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from aeroctl.closedloop import LoopEvaluator, sweep_gainset
from aeroctl.design import design_gainset, parse_speeds
from aeroctl.errors import UserError
from aeroctl.gainset import load_gainset
from aeroctl.model import load_model
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT

PAPER = REPO_ROOT / "gains" / "sets" / "paper-19p06.toml"
SCHED = REPO_ROOT / "gains" / "sets" / "schedule-1-37.toml"
SERVO = REPO_ROOT / "gains" / "sets" / "schedule-servo-1-37.toml"
SERVO_PT = REPO_ROOT / "gains" / "sets" / "u19p06-servo.toml"
AEROCTL = [sys.executable, "-m", "aeroctl.cli"]


@pytest.fixture(scope="module")
def rig():
    return load_model(DEFAULT_MODEL)


def test_committed_sets_were_designed_from_the_current_model(rig):
    for p in (PAPER, SCHED, SERVO, SERVO_PT):
        assert load_gainset(p).meta["model_sha256"] == rig.content_sha256


def test_paper_set_is_valid_from_16_to_24_mps():
    gs = load_gainset(PAPER)
    assert gs.design_speeds_mps == [19.06]
    assert gs.entry_for(16.0) is not None and gs.entry_for(24.0) is not None


def test_paper_set_stable_inside_its_interval_and_unstable_just_outside(rig):
    gs = load_gainset(PAPER)
    e = gs.entries[0]
    ev = LoopEvaluator(rig, gs)
    for U in np.linspace(e.airspeed_lo_mps, e.airspeed_hi_mps, 60):
        assert ev.radius_observer(float(U)) < 1.0, U
    # the upper end is the true stability boundary (to 1 mm/s), not a margin
    assert ev.radius_observer(e.airspeed_hi_mps + 0.01) > 1.0
    if e.airspeed_lo_mps > 0.2:
        assert ev.radius_observer(e.airspeed_lo_mps - 0.01) > 1.0


@pytest.mark.slow
def test_schedule_is_stable_with_observer_from_1_to_35_mps(rig):
    gs = load_gainset(SCHED)
    assert len(gs.entries) > 1
    ev = LoopEvaluator(rig, gs)
    for U in np.arange(1.0, 35.01, 0.25):
        assert gs.entry_for(float(U)) is not None, U
        assert ev.radius_observer(float(U)) < 1.0, U
        assert ev.radius_full_state(float(U)) < 1.0, U


@pytest.mark.slow
def test_closedloop_sweep_brackets_the_interval_ends(rig):
    gs = load_gainset(PAPER)
    for kw in ({}, {"frame_hold": False, "quantised": False}):
        coarse = sweep_gainset(rig, gs, 0.5, 40.0, 21, **kw)
        fine = sweep_gainset(rig, gs, 0.5, 40.0, 301, **kw)
        assert coarse.stable_range_mps[1] == pytest.approx(fine.stable_range_mps[1], abs=1e-6)
    # the single-rate float analysis is the one the paper set's file recorded
    assert coarse.stable_range_mps[1] == pytest.approx(gs.entries[0].checks["stable_interval_mps"][1], abs=1e-6)


@pytest.mark.slow
def test_frame_hold_costs_the_paper_set_stable_range(rig):
    """The servo latches every 20th command (50 Hz frames on a 1 kHz tick): the paper's set,
    stable to 24.66 m/s single-rate, is stable only to ~21.5 m/s as flown."""
    gs = load_gainset(PAPER)
    held = sweep_gainset(rig, gs, 0.5, 40.0, 41).stable_range_mps[1]
    plain = sweep_gainset(rig, gs, 0.5, 40.0, 41, frame_hold=False, quantised=False).stable_range_mps[1]
    assert plain == pytest.approx(24.656, abs=0.01)
    assert 20.0 < held < plain - 2.0


def test_frame_hold_matrix_is_the_tick_loop_when_every_command_is_latched(rig):
    from aeroctl.closedloop import entry_arrays, frame_hold_loop_matrix, observer_loop_matrix, plant_discrete

    gs = load_gainset(SERVO_PT)
    c = entry_arrays(gs.entries[0])
    Phi, Gamma, C = plant_discrete(rig, 19.06, gs.tick_hz)
    M1 = frame_hold_loop_matrix(Phi, Gamma, C, c, 1)
    want = np.linalg.eigvals(observer_loop_matrix(Phi, Gamma, C, c))
    got = np.linalg.eigvals(M1)
    got = got[np.abs(got) > 1e-12]
    assert np.sort(np.abs(got)) == pytest.approx(np.sort(np.abs(want)), rel=1e-9, abs=1e-12)


@pytest.mark.slow
def test_servo_schedule_is_stable_as_flown_from_1_to_40_mps(rig):
    gs = load_gainset(SERVO)
    ev = LoopEvaluator(rig, gs, quantised=True, frame_hold=True)
    for U in np.arange(1.0, 40.0, 0.5):
        assert gs.entry_for(float(U)) is not None, U
        assert ev.radius_observer(float(U)) < 1.0, U
    lo, hi = gs.design["held_range_mps"]
    assert lo <= 1.0 and hi >= 35.0
    assert gs.valid_range_mps == pytest.approx(tuple(gs.design["valid_range_mps"]), abs=1e-3)


def test_design_refuses_an_entry_that_holds_nowhere(rig, monkeypatch):
    from aeroctl import design as dmod
    from aeroctl import heldrange

    r = design_gainset(rig, [7.0, 19.0], "nowhere", str(DEFAULT_MODEL))
    monkeypatch.setattr(heldrange, "held_range", lambda *a, **k: heldrange.HeldRange([14.0, 25.0], [[14.0, 25.0]]))
    with pytest.raises(UserError, match="7.0 m/s entry .* holds nowhere"):
        dmod.apply_analysis(rig, r.doc, DEFAULT_MODEL)
    r = design_gainset(rig, [7.0, 19.0], "clipped", str(DEFAULT_MODEL))
    monkeypatch.setattr(heldrange, "held_range", lambda *a, **k: heldrange.HeldRange([12.0, 20.0], [[12.0, 20.0]]))
    dmod.apply_analysis(rig, r.doc, DEFAULT_MODEL)
    assert r.doc["entry"][0]["airspeed_lo_mps"] == 12.0
    assert r.doc["entry"][-1]["airspeed_hi_mps"] == 20.0
    assert r.doc["design"]["valid_range_mps"] == [12.0, 20.0]


@pytest.mark.slow
def test_quantised_check_refuses_a_too_coarse_format(rig):
    with pytest.raises(UserError, match="refusing to write the gain set"):
        design_gainset(rig, [19.06], "coarse", "m.toml", q_override={"k": 4})
    with pytest.raises(UserError, match="quantised closed loop is unstable"):
        design_gainset(rig, [19.06], "coarse", "m.toml", q_override={"phi": 4})
    # the chosen formats pass, with a tiny margin loss
    r = design_gainset(rig, [19.06], "fine", "m.toml")
    assert abs(r.doc["entry"][0]["checks"]["margin_loss"]) < 1e-3


def test_parse_speeds():
    assert parse_speeds("1:37:6") == [1, 7, 13, 19, 25, 31, 37]
    assert parse_speeds("3, 19.06,30") == [3, 19.06, 30]
    for bad in ("1:37", "5:1:1", "a,b", "3,2", "1:37:0"):
        with pytest.raises(UserError):
            parse_speeds(bad)


def run(*args):
    return subprocess.run([*AEROCTL, *args], capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_closedloop_cli_json_for_the_paper_set(tmp_path):
    r = run("closedloop", "--gains", str(PAPER), "--json", "--out", str(tmp_path), "--no-held")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    lo, hi = d["stable_range_mps"]
    assert lo <= 16.0 and hi >= 21.0  # 24.66 single-rate; the frame hold costs ~3 m/s
    assert 0 < d["min_damping_ratio"] < 1
    assert d["design_speeds_mps"] == [19.06]
    assert (tmp_path / "closedloop.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_closedloop_held_range_agrees_with_bisection_in_aeroctl_sim(tmp_path):
    """The paper's set (never clipped to a held range, so its ends are the loop's own): the
    release closedloop names as failing just above the held range holds 0.25 m/s below its
    upper end and fails 0.5 m/s above it, in the build it named, by ``aeroctl sim``."""
    r = run("closedloop", "--gains", str(PAPER), "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["stable_range_mps"] and d["held_range_mps"]
    lo, hi = d["held_range_mps"]
    assert hi < d["stable_range_mps"][1]  # the nonlinear figure is the smaller one here
    f = d["held_failure_above"]
    ic = f"h={f['h_m']},alpha={f['alpha_rad']}"

    def verdict(u):
        r = run(
            "sim",
            "--gains",
            str(PAPER),
            "--speed",
            str(u),
            "--ic",
            ic,
            "--duration",
            "4",
            "--numeric",
            f["numeric"],
            "--no-rrd",
            "--json",
            "--out",
            str(tmp_path / f"sim{u}"),
        )
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)["verdict"]

    assert verdict(round(hi - 0.25, 3)) in ("decayed", "decaying")
    assert verdict(round(hi + 0.5, 3)) not in ("decayed", "decaying")


@pytest.mark.slow
def test_design_cli_writes_a_loadable_set_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "s.toml"
    r = run(
        "design",
        "--schedule",
        "13,19.06",
        "--out",
        str(out),
        "--json",
        "--no-held",
        "--png-dir",
        str(tmp_path / "png"),
        "--tick-hz",
        "500",
    )
    assert r.returncode == 0, r.stderr
    gs = load_gainset(out)
    assert gs.tick_hz == 500.0 and len(gs.entries) == 2
    assert json.loads(r.stdout)["content_sha256"] == gs.content_sha256
    assert (tmp_path / "png" / "closedloop.png").exists()
    before = out.read_bytes()
    r = run("design", "--speed", "19.06", "--out", str(out), "--png-dir", str(tmp_path / "png"))
    assert r.returncode == 2 and "already exists" in r.stderr
    assert out.read_bytes() == before


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--speed", "nan"], "must be finite"),
        (["--speed", "100"], "--speed must be in"),
        (["--schedule", "5:1:1"], "need start < stop"),
        (["--speed", "19", "--tick-hz", "1"], "--tick-hz must be in"),
        (["--speed", "19", "--weight", "foo=1"], "unknown weight name"),
        (["--speed", "19", "--weights", "/nonexistent.toml"], "no such file"),
        (["--speed", "19", "--frac-bits", "k=3"], "refusing to write"),
    ],
)
def test_design_bad_arguments_give_one_line_error_and_write_nothing(cli, tmp_path, args, needle):
    out = tmp_path / "x.toml"
    r = cli("design", "--out", str(out), "--png-dir", str(tmp_path / "png"), *args)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert not list(tmp_path.glob("*.toml")) and not list(tmp_path.glob(".*tmp"))


def test_closedloop_bad_gain_file_is_one_line_error(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text()[:5000])
    r = cli("closedloop", "--gains", str(bad), "--out", str(tmp_path))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
