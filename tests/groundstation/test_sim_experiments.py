"""The paper's three experiments in the simulator (aeroctl sim): A, --arm-at T into a growing
oscillation; B, armed by the release (the default); C, armed before --push / --impulse; a dead
encoder still trips while a pushing hand does not."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from aeroctl.paths import GAIN_SETS_DIR, REPO_ROOT
from aeroctl.runfile import read_run
from aeroctl.simrun import Scenario, run_scenario

pytestmark = pytest.mark.slow

U19 = str(GAIN_SETS_DIR / "u19p06-h20.toml")


def _sim(tmp_path, *args):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "aeroctl",
            "sim",
            "--gains",
            U19,
            *map(str, args),
            "--no-rrd",
            "--json",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=300,
    )
    return r, (json.loads(r.stdout) if r.returncode == 0 else None)


def _armed_at(run_dir) -> float:
    run = read_run(run_dir / "run.bin")
    st = np.asarray(run["safety_state"])
    return float(np.asarray(run["t_s"])[np.argmax(st == 1)]) if (st == 1).any() else float("nan")


def test_b_arms_itself_on_the_first_ticks_after_the_release(tmp_path):
    r, res = _sim(tmp_path, "--speed", 16, "--ic", "h=0.01", "--duration", 3)
    assert r.returncode == 0, r.stderr
    assert res["verdict"] == "decayed" and res["tripped"] is None
    assert 0.0 < _armed_at(tmp_path / "o") < 0.02  # 10 mm: the band is left within a few ms


def test_a_arm_at_switches_control_on_into_the_growing_oscillation(tmp_path):
    r, res = _sim(tmp_path, "--speed", 16, "--ic", "h=0.002", "--arm-at", 3, "--duration", 10, "--compare")
    assert r.returncode == 0, r.stderr
    assert _armed_at(tmp_path / "o") == 3.0
    run = read_run(tmp_path / "o" / "run.bin")
    t, h = np.asarray(run["t_s"]), np.abs(np.asarray(run["h_m"]))
    assert h[(t > 2.5) & (t < 3.0)].max() > 0.002  # it grew while disarmed
    assert res["verdict"] == "decayed" and res["open_loop"]["verdict"] != "decayed"


def test_c_a_hand_and_a_kick_on_the_armed_wing_never_trip(tmp_path):
    r, res = _sim(
        tmp_path,
        "--speed",
        25,
        "--ic",
        "h=0",
        "--arm-at",
        -0.5,
        "--duration",
        8,
        "--push",
        "h=0.01,alpha_deg=-2,at=0.5,for=1",
        "--impulse",
        "at=5,for=0.02,force=20,moment=0",
    )
    assert r.returncode == 0, r.stderr
    assert res["tripped"] is None and res["verdict"] == "decayed", res
    assert res["max_abs_h_m"] > 0.008  # the hand did move it


def test_c_a_dead_encoder_trips_under_the_same_hand(tmp_path):
    sc = Scenario(
        name="dead-pitch",
        gains=U19,
        speed_mps=16.0,
        duration_s=4.0,
        arm_at_s=-0.5,
        push=[{"h_m": 0.01, "alpha_rad": 0.0175, "at_s": 0.5, "for_s": 1.0}],
        faults={"dropout": [{"channel": "alpha", "t_s": 0.1, "ticks": 100000}]},
    )
    _, res = run_scenario(sc, tmp_path / "dead")
    assert res["tripped"] is not None and res["tripped"]["reason"] == "sensor_inconsistent", res


def test_bad_experiment_options_are_one_line_errors(tmp_path):
    for args, msg in (
        (["--push", "h=0.01,at=1"], "for="),
        (["--push", "h=x,at=1,for=1"], "not a number"),
        (["--push", "grip=1,at=1,for=1"], "--push"),
        (["--impulse", "at=1,for=0"], "for="),
        (["--arm-at", "-5"], "arm_at_s"),
    ):
        r, _ = _sim(tmp_path, "--speed", 16, *args)
        assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.parametrize("speed", [1.0, 6.0])
def test_b_arms_on_a_slow_pitch_release_at_low_airspeed(tmp_path, speed):
    # A 5 deg pitch release at low airspeed accelerates slowly (the pitch spring alone): it leaves
    # the hold band ~37 ms after the release, before it moves release_counts in 8 ticks. The
    # detector keeps watching for that speed for 0.1 s after the band is left; before, it took the
    # release for a hand easing the wing and never armed (held range from 8.16 m/s, not 0.5).
    r, res = _sim(tmp_path, "--speed", speed, "--ic", "alpha=0.0875", "--duration", 2)
    assert r.returncode == 0, r.stderr
    assert res["tripped"] is None, res
    assert 0.03 < _armed_at(tmp_path / "o") < 0.15
    assert res["max_abs_flap_deg"] > 0.05  # the loop flew
