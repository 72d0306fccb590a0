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
AEROCTL = [sys.executable, "-m", "aeroctl.cli"]


@pytest.fixture(scope="module")
def rig():
    return load_model(DEFAULT_MODEL)


def test_committed_sets_were_designed_from_the_current_model(rig):
    for p in (PAPER, SCHED):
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
    coarse = sweep_gainset(rig, gs, 0.5, 40.0, 21)
    fine = sweep_gainset(rig, gs, 0.5, 40.0, 301)
    assert coarse.stable_range_mps[1] == pytest.approx(fine.stable_range_mps[1], abs=1e-6)
    assert coarse.stable_range_mps[1] == pytest.approx(gs.entries[0].checks["stable_interval_mps"][1], abs=1e-6)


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
    r = run("closedloop", "--gains", str(PAPER), "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    lo, hi = d["stable_range_mps"]
    assert lo <= 16.0 and hi >= 24.0
    assert 0 < d["min_damping_ratio"] < 1
    assert d["design_speeds_mps"] == [19.06]
    assert (tmp_path / "closedloop.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_design_cli_writes_a_loadable_set_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "s.toml"
    r = run(
        "design",
        "--schedule",
        "19.06,25",
        "--out",
        str(out),
        "--json",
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
