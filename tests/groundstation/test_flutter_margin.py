"""Flutter-margin prediction and the campaign, in the simulator with noise and quantisation."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from aeroctl.flutter import sweep
from aeroctl.flutter_campaign import Excitation, SimStepper, run_campaign
from aeroctl.model import load_model
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.simrun import Scenario, run_scenario

pytestmark = pytest.mark.slow


def aeroctl(*args):
    return subprocess.run([sys.executable, "-m", "aeroctl", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def open_campaign(tmp_path_factory):
    """The issue's campaign: 6..13 m/s (at most 85 % of flutter), then 14 is refused."""
    out = tmp_path_factory.mktemp("campaign")
    r = aeroctl(
        "campaign", "--speeds", "6,8,10,12,13,14", "--excite", "prbs", "--min-margin", "0.1", "--out", out, "--json"
    )
    assert r.returncode == 0, r.stderr
    return out, json.loads(r.stdout)


def test_open_loop_runs_to_13_mps_predict_the_flutter_speed_within_3_percent(open_campaign):
    out, d = open_campaign
    uf = sweep(load_model(DEFAULT_MODEL)).flutter_speed_mps
    assert abs(uf - 15.33) < 0.01
    flown = [s["airspeed_mps"] for s in d["steps"]]
    assert flown == [6, 8, 10, 12, 13] and max(flown) <= 0.85 * uf
    p = d["prediction"]
    assert p["primary"] == "zimmerman-weissenburger" and not d["closed_loop"]
    assert abs(p["predicted_speed_mps"] - uf) / uf < 0.03, p["predicted_speed_mps"]
    lo, hi = p["predicted_band_mps"]
    assert lo <= p["predicted_speed_mps"] <= hi
    # every run is logged, and the campaign record says what each step found
    for s in d["steps"]:
        assert Path(s["run"]).exists() and len(s["modes"]) == 2


def test_the_campaign_stops_before_the_step_whose_predicted_margin_is_below_the_threshold(open_campaign):
    out, d = open_campaign
    assert d["stopped"].startswith("before 14 m/s: predicted margin")
    lo = d["prediction"]["predicted_band_mps"][0]
    assert 1 - 14 / lo < 0.1 and 1 - 13 / lo >= 0.1 - 1e-9  # 13 was still allowed
    assert json.loads((out / "campaign.json").read_text())["stopped"] == d["stopped"]
    assert (out / "campaign.png").stat().st_size > 10_000
    assert any("predicted flutter speed" in ln for ln in d["log"])


def test_margin_cli_predicts_from_runs_and_writes_the_plot(open_campaign, tmp_path):
    out, d = open_campaign
    runs = [s["run"] for s in d["steps"]]
    png = tmp_path / "m.png"
    r = aeroctl("margin", *runs, "--png", png, "--json")
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["predicted_speed_mps"] == pytest.approx(d["prediction"]["predicted_speed_mps"], rel=1e-6)
    assert m["zimmerman_weissenburger"]["degree"] == 1 and m["damping_trend"]["points"]
    assert png.stat().st_size > 10_000
    txt = aeroctl("margin", *runs[:2], "--png", tmp_path / "two.png")
    assert txt.returncode == 0 and "Zimmerman-Weissenburger" in txt.stdout


def test_margin_refuses_bad_input_in_one_line(cli, open_campaign, tmp_path):
    out, d = open_campaign
    for args, what in (
        (["/nonexistent/run"], "no such file"),
        ([d["steps"][0]["run"], "--png", tmp_path / "x.jpg"], "must end in .png"),
    ):
        r = cli("margin", *args)
        assert r.returncode == 2 and what in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "args,what",
    [
        (["--speeds", "12:16:2"], "covers"),  # 16 m/s is above flutter
        (["--speeds", "8,6"], "strictly increasing"),
        (["--speeds", "6,8", "--amplitude-deg", "20"], "amplitude"),
        (["--speeds", "6,8", "--target", "rig", "--port", "/dev/null"], "bridge"),
    ],
)
def test_campaign_refuses_bad_input_before_flying(cli, tmp_path, args, what):
    r = cli("campaign", *args, "--out", tmp_path / "c")
    assert r.returncode == 2 and what in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir())


def held(gains, U, out) -> bool:
    """The controlled rig holds a 10 mm release at U: no trip, no oscillation left above 3 deg."""
    sc = Scenario(name="held", gains=str(gains), speed_mps=U, duration_s=12.0, noise_counts=(1.0, 1.0), ic_h_m=0.01)
    run, res = run_scenario(sc, out)
    t, a = np.asarray(run["t_s"]), np.abs(np.asarray(run["y_alpha_rad"]))
    # armed by the release (aeroctl sim's default: the firmware arms itself a few ms after it)
    armed = res["runner_exit"] == 0 and bool((np.asarray(run["safety_state"])[t < 0.1] == 1).any())
    assert armed or U > 39, res["runner_messages"]  # refused only above the firmware's range
    return bool(armed and not res["tripped"] and a[t > 9].max() < math.radians(3))


def test_closed_loop_runs_predict_the_top_of_the_held_range_within_5_percent(tmp_path):
    # the reference: bisection in the simulator on schedule-1-37, a set whose held range ends
    # where its loop loses stability (the servo-aware schedule the firmware flies now holds up
    # to the firmware's 40 m/s airspeed ceiling, so it has no flutter-limited top to predict)
    SCHEDULE_GAINS = GAIN_SETS_DIR / "schedule-1-37.toml"  # noqa: N806
    lo, hi = 15.0, 39.0
    assert held(SCHEDULE_GAINS, lo, tmp_path / "b") and not held(SCHEDULE_GAINS, hi, tmp_path / "b")
    while hi - lo > 0.1:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if held(SCHEDULE_GAINS, mid, tmp_path / "b") else (lo, mid)
    top = 0.5 * (lo + hi)
    speeds = [round(f * top, 1) for f in (0.88, 0.91, 0.94, 0.97)]
    st = SimStepper(str(SCHEDULE_GAINS), str(DEFAULT_MODEL), (1.0, 1.0), seed=1)
    res = run_campaign(
        st,
        speeds,
        Excitation("prbs", 1.0, 60.0),
        tmp_path / "c",
        load_model(DEFAULT_MODEL).rho,
        min_margin=None,
        say=lambda s: None,
    )
    p = res.prediction
    assert res.closed_loop and p["primary"] == "damping-trend"
    assert [s["airspeed_mps"] for s in res.steps] == speeds
    assert abs(p["predicted_speed_mps"] - top) / top < 0.05, (p["predicted_speed_mps"], top)
