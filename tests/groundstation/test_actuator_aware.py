"""Actuator-aware control on the loop that flies (firmware host build, float and fixed, against hostsim): the
servo-aware schedule's done-criteria, the observer's start, the hand's release, and the verdicts
near flutter built on purpose."""

import math

import numpy as np
import pytest

from aeroctl.paths import GAIN_SETS_DIR, REPO_ROOT
from aeroctl.simrun import Scenario, run_scenario

SERVO = str(GAIN_SETS_DIR / "schedule-servo-1-37.toml")
COULOMB = str(REPO_ROOT / "gains" / "models" / "nata-1997-coulomb.toml")
HOLDS = ("decayed", "decaying")


def run(tmp_path, **kw):
    kw.setdefault("duration_s", 4.0)
    kw.setdefault("gains", SERVO)
    return run_scenario(Scenario(**kw), tmp_path / kw.get("name", "run"))


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_paper_release_at_31p4_decays_within_2s_with_at_most_10deg_of_flap(tmp_path, numeric):
    _, res = run(tmp_path, speed_mps=31.4, ic_h_m=-0.007, ic_alpha_rad=-0.0875, numeric=numeric)
    assert res["tripped"] is None
    assert res["verdict"] == "decayed"
    assert res["settling_time_s"] <= 2.0
    assert res["max_abs_flap_deg"] <= 10.0


@pytest.mark.parametrize("numeric", ["float", "fixed"])
@pytest.mark.parametrize("speed", [1.0, 35.0])
def test_schedule_holds_a_10mm_release_from_1_to_35_mps(tmp_path, numeric, speed):
    _, res = run(tmp_path, speed_mps=speed, ic_h_m=0.01, numeric=numeric, duration_s=6.0)
    assert res["tripped"] is None
    assert res["verdict"] in HOLDS


def test_10mm_release_at_16_mps_settles_within_1p5_s(tmp_path):
    _, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.01)
    assert res["verdict"] == "decayed"
    assert res["settling_time_s"] <= 1.5


def test_release_instant_is_t0_in_steady_flow(tmp_path):
    r, _ = run(tmp_path, speed_mps=20.0, ic_h_m=0.01, ic_alpha_rad=0.05, duration_s=0.2)
    assert r["t_s"][0] == 0.0
    assert r["h_m"][0] == pytest.approx(0.01, abs=1e-12)
    assert r["alpha_rad"][0] == pytest.approx(0.05, abs=1e-12)
    assert r["h_dot_m_s"][0] == 0.0 and r["alpha_dot_rad_s"][0] == 0.0
    # lag states at their equilibrium q / p_i around the held wing (p_i = b_i U / b)
    p1, p2 = 0.0455 * 20.0 / 0.135, 0.3 * 20.0 / 0.135
    assert r["zeta_alpha1"][0] == pytest.approx(0.05 / p1, rel=1e-9)
    assert r["zeta_alpha2"][0] == pytest.approx(0.05 / p2, rel=1e-9)
    assert r["zeta_h1"][0] == pytest.approx(0.01 / p1, rel=1e-9)


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_control_switched_on_while_the_wing_already_oscillates(tmp_path, numeric):
    """Open loop above flutter the motion grows; arming 1.5 s after the release catches it."""
    r, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.005, arm_at_s=1.5, duration_s=6.0, numeric=numeric)
    t = r["t_s"]
    before = np.max(np.abs(r["alpha_rad"][(t > 0.5) & (t < 1.5)]))
    assert before > math.radians(0.5)  # it was oscillating when control started
    assert res["tripped"] is None
    assert res["verdict"] == "decayed"


def test_slow_growth_just_above_flutter_is_diverged_not_lco(tmp_path):
    """15.45 m/s with the linear cam (flutter 15.33 m/s): the envelope grows by a few %/s."""
    _, res = run(tmp_path, speed_mps=15.45, ic_h_m=0.001, open_loop=True, gains=None, duration_s=10.0)
    assert res["verdict"] == "diverged"
    assert res["growth_per_s"] > 0


def test_slow_decay_just_below_flutter_is_decaying(tmp_path):
    _, res = run(tmp_path, speed_mps=15.2, ic_h_m=0.001, open_loop=True, gains=None, duration_s=10.0)
    assert res["verdict"] == "decaying"
    assert res["growth_per_s"] < 0


def test_wing_held_off_centre_by_coulomb_friction_is_stuck(tmp_path):
    r, res = run(tmp_path, model=COULOMB, speed_mps=2.0, ic_alpha_rad=0.02, open_loop=True, gains=None, duration_s=6.0)
    assert res["verdict"] == "stuck"
    assert abs(r["alpha_rad"][-1]) > 0.05 * 0.02
