"""Innovation monitor on the host runner: no trip in normal operation, SENSOR_INCONSISTENT on a
frozen encoder while the wing moves (firmware/core/innov.h; thresholds in app_params_from_rig)."""

from __future__ import annotations

import pytest

from aeroctl.paths import GAIN_SETS_DIR
from aeroctl.simrun import Scenario, run_scenario

U19 = str(GAIN_SETS_DIR / "u19p06-h20.toml")
SCH = str(GAIN_SETS_DIR / "schedule-1-37.toml")

NOMINAL = {
    "u19-16": dict(gains=U19, speed_mps=16.0, duration_s=6.0),
    "u19-25-edge": dict(gains=U19, speed_mps=25.0, duration_s=6.0),
    "sched-31p4": dict(gains=SCH, speed_mps=31.4, duration_s=6.0),
    "sched-ramp-10-30": dict(gains=SCH, profile=[[0.0, 10.0], [20.0, 30.0]], duration_s=20.0),
    "sched-noise-1count": dict(gains=SCH, speed_mps=19.06, duration_s=6.0, noise_counts=(1.0, 1.0)),
    "u19-25-noise-1count": dict(gains=U19, speed_mps=25.0, duration_s=6.0, noise_counts=(1.0, 1.0)),
    "sched-cam-15": dict(gains=SCH, speed_mps=15.0, duration_s=6.0, cam="nonlinear"),
    "u19-25-fixed": dict(gains=U19, speed_mps=25.0, duration_s=6.0, numeric="fixed"),
}


@pytest.mark.parametrize("name", sorted(NOMINAL))
def test_normal_operation_never_trips(name, tmp_path):
    sc = Scenario(name=name, ic_h_m=0.01, **NOMINAL[name])
    run, res = run_scenario(sc, tmp_path / name)
    assert res["runner_exit"] == 0, res["runner_messages"]
    assert res.get("tripped") is None, f"{name}: tripped {res['tripped']}"
    assert res["verdict"] == "decayed"


# (gains, speed, channel, dropout time, latest trip after the dropout [s]); measured 0.10-0.36 s,
# except the plunge counter dying with the wing at rest at 31.4 m/s: since the observer starts
# from the held wing (issue 16) the residual motion at 1 s is ~0.3 mm, the frozen plunge reads
# about the truth, and the loop with it dead grows slowly (pitch +-0.4 deg at 2 s) until the
# innovation fires the rule: measured 3.9 s after the dropout (float)
DROPOUTS = {
    "h-at-release": (SCH, 19.06, "h", 0.05, 0.2),
    "alpha-at-release": (SCH, 19.06, "alpha", 0.05, 0.5),
    "h-31p4-wing-at-rest-then-diverging": (SCH, 31.4, "h", 1.0, 5.0),
    "alpha-31p4-wing-at-rest-then-diverging": (SCH, 31.4, "alpha", 1.0, 0.3),
}


@pytest.mark.parametrize("numeric", ["float", "fixed"])
@pytest.mark.parametrize("name", sorted(DROPOUTS))
def test_dropout_while_moving_trips_sensor_inconsistent(name, numeric, tmp_path):
    gains, u, ch, t0, within = DROPOUTS[name]
    sc = Scenario(name=name, gains=gains, speed_mps=u, ic_h_m=0.01, duration_s=t0 + within + 0.5, numeric=numeric,
                  faults={"dropout": [{"channel": ch, "t_s": t0, "ticks": 100000}]})
    run, res = run_scenario(sc, tmp_path / name)
    tr = res.get("tripped")
    assert tr is not None, f"{name}: no trip ({res['verdict']})"
    assert tr["reason"] == "sensor_inconsistent", tr
    assert t0 + 0.09 <= tr["time_s"] <= t0 + within, tr


def test_dropout_of_a_wing_at_rest_is_not_detected_and_harmless(tmp_path):
    """16 m/s: the wing has settled by 1.3 s (the observer starts at the measured positions since
    issue 15); a frozen counter then reads the truth and stays so."""
    sc = Scenario(name="rest", gains=U19, speed_mps=16.0, ic_h_m=0.01, duration_s=5.0,
                  faults={"dropout": [{"channel": "h", "t_s": 2.0, "ticks": 5000}]})
    run, res = run_scenario(sc, tmp_path / "rest")
    assert res.get("tripped") is None
    assert res["verdict"] == "decayed"
