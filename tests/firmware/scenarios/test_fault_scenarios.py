"""Fault-injection scenarios (tests/firmware/scenarios/*.toml) on the lockstep runner, checked from telemetry.

Each file is an aeroctl scenario (aeroctl.simrun.load_scenario) whose [expect] table says what
the run's telemetry must show. Keys understood here:

  description      one line, printed on failure
  verdict          aeroctl.analysis.classify verdict, exactly
  verdict_in       ... one of these (e.g. ["decayed", "tripped"]: never a silent divergence)
  trip_reason      the latched trip reason (safety_trip_names), exactly
  trip_reason_in   ... one of these, if the run tripped
  trip_window_s    [lo, hi]: first FAULT record within these times
  trip_alpha_min_deg  |alpha| (true state) at the trip at least this (stall really reached)
  servo_neutral    after the trip: applied flap goes to exactly 0 at no more than the servo
                   rate limit per tick, monotonically, stays 0, pulse = neutral and the
                   SERVO_NEUTRAL status bit is set
  rate_limited     the SERVO_RATE_LIMITED status bit was set on some tick
  overruns_total   telemetry overrun counter at the end
  glitches_min     telemetry glitch counter at the end at least this
  xfail            a known finding (RELIABILITY.md): the expectation is right but the firmware
                   does not meet it yet; strict, so a fix makes the test fail until the key goes

Every scenario also checks the telemetry tick counter is continuous (no lost record).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from aeroctl.simrun import load_scenario, run_scenario

HERE = Path(__file__).resolve().parent
SCENARIOS = sorted(HERE.glob("*.toml"))
STATUS_SERVO_RATE_LIMITED = 4  # app_status_bit_t
STATUS_SERVO_NEUTRAL = 5
KNOWN_EXPECT = {
    "description",
    "verdict",
    "verdict_in",
    "trip_reason",
    "trip_reason_in",
    "trip_window_s",
    "trip_alpha_min_deg",
    "servo_neutral",
    "rate_limited",
    "overruns_total",
    "glitches_min",
    "xfail",
}


def servo_model(model_path: str) -> dict:
    with open(model_path, "rb") as f:
        return tomllib.load(f)["servo"]


def check_servo_neutral(run, i_trip: int, tick_hz: float, servo: dict) -> None:
    """Applied flap returns to exactly 0 at the rate limit after the trip and stays there."""
    fl = np.asarray(run["flap_applied_rad"], dtype=float)
    step_max = servo["rate_limit_rad_per_s"] / tick_hz
    prev = fl[i_trip - 1] if i_trip > 0 else 0.0
    seg = np.concatenate([[prev], fl[i_trip:]])
    d = np.diff(seg)
    assert np.all(np.abs(d) <= step_max * (1 + 1e-5) + 1e-9), (
        f"flap moved {np.max(np.abs(d)):.5f} rad in a tick after the trip (rate limit {step_max:.5f})"
    )
    mag = np.abs(seg)
    assert np.all(np.diff(mag) <= 1e-9), "flap moved away from neutral after the trip"
    need = int(math.ceil(abs(prev) / step_max)) + 1
    zero = np.flatnonzero(fl[i_trip:] == 0.0)
    assert len(zero), "flap never reached neutral after the trip"
    assert zero[0] <= need, f"flap reached neutral {zero[0]} ticks after the trip, rate limit allows {need}"
    assert np.all(fl[i_trip + zero[0] :] == 0.0), "flap left neutral after reaching it"
    k = i_trip + zero[0]
    assert np.allclose(run["pulse_us"][k:], servo["pulse_neutral_us"]), "servo pulse is not neutral after the trip"
    bits = np.asarray(run["status_bits"][k:], dtype=np.uint32)
    assert np.all(bits & (1 << STATUS_SERVO_NEUTRAL)), "SERVO_NEUTRAL status bit not reported after the trip"


def check(sc, run, res) -> None:
    ex = sc.expect
    unknown = set(ex) - KNOWN_EXPECT
    assert not unknown, f"unknown [expect] key(s) {sorted(unknown)}"
    ticks = np.asarray(run["tick"], dtype=np.int64)
    assert len(ticks) > 0, "no telemetry"
    assert np.all(np.diff(ticks) == 1), "telemetry tick counter not continuous (lost records)"

    verdict = res["verdict"]
    if "verdict" in ex:
        assert verdict == ex["verdict"], f"verdict {verdict}, expected {ex['verdict']} ({res.get('tripped')})"
    if "verdict_in" in ex:
        assert verdict in ex["verdict_in"], f"verdict {verdict}, expected one of {ex['verdict_in']}"
    tripped = res.get("tripped")
    if "trip_reason" in ex:
        assert tripped and tripped["reason"] == ex["trip_reason"], f"trip {tripped}, expected {ex['trip_reason']}"
    if "trip_reason_in" in ex and tripped:
        assert tripped["reason"] in ex["trip_reason_in"], f"trip {tripped}, expected one of {ex['trip_reason_in']}"
    if tripped:
        i_trip = int(np.flatnonzero(run["safety_state"] == run.meta["fault_state_code"])[0])
        assert np.all(run["safety_state"][i_trip:] == run.meta["fault_state_code"]), "FAULT did not latch"
    if "trip_window_s" in ex:
        lo, hi = ex["trip_window_s"]
        assert tripped and lo <= tripped["time_s"] <= hi, f"trip {tripped} outside [{lo}, {hi}] s"
    if "trip_alpha_min_deg" in ex:
        a = math.degrees(abs(float(run["alpha_rad"][i_trip])))
        assert a >= ex["trip_alpha_min_deg"], f"|alpha| at the trip {a:.2f} deg < {ex['trip_alpha_min_deg']}"
    if ex.get("servo_neutral") and verdict == "tripped":
        check_servo_neutral(run, i_trip, sc.tick_hz, servo_model(sc.model))
    elif ex.get("servo_neutral") and "verdict" in ex and ex["verdict"] == "tripped":
        raise AssertionError("expected a trip for the servo-neutral check")
    if ex.get("rate_limited"):
        bits = np.asarray(run["status_bits"], dtype=np.uint32)
        assert np.any(bits & (1 << STATUS_SERVO_RATE_LIMITED)), "servo rate limit never reached"
    if "overruns_total" in ex:
        assert int(run["overruns_total"][-1]) == ex["overruns_total"]
    if "glitches_min" in ex:
        assert int(run["glitches_total"][-1]) >= ex["glitches_min"]
    assert res["runner_exit"] == 0, f"runner exit {res['runner_exit']}: {res['runner_messages']}"


def _param(p: Path):
    with open(p, "rb") as f:
        xf = tomllib.load(f).get("expect", {}).get("xfail")
    marks = [pytest.mark.xfail(strict=True, reason=xf)] if xf else []
    return pytest.param(p, id=p.stem, marks=marks)


@pytest.mark.parametrize("path", [_param(p) for p in SCENARIOS])
def test_fault_scenario(path: Path, tmp_path: Path) -> None:
    sc = load_scenario(path)
    assert sc.expect, f"{path.name}: no [expect] table"
    run, res = run_scenario(sc, tmp_path / sc.name)
    try:
        check(sc, run, res)
    except AssertionError as exc:
        raise AssertionError(f"{path.name} ({sc.expect.get('description', '')}): {exc}") from None


def test_scenario_set_is_complete() -> None:
    """The issue's fault list is covered by a scenario file each."""
    names = {p.stem for p in SCENARIOS}
    for need in (
        "glitch_alpha",
        "dropout_alpha",
        "stall_paper_10mm",
        "rate_sat_37mps",
        "gs_silent",
        "overrun_one",
        "overrun_limit",
    ):
        assert need in names
