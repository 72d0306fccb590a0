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
# from the held wing the residual motion at 1 s is ~0.3 mm, the frozen plunge reads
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
    sc = Scenario(
        name=name,
        gains=gains,
        speed_mps=u,
        ic_h_m=0.01,
        duration_s=t0 + within + 0.5,
        numeric=numeric,
        faults={"dropout": [{"channel": ch, "t_s": t0, "ticks": 100000}]},
    )
    run, res = run_scenario(sc, tmp_path / name)
    tr = res.get("tripped")
    assert tr is not None, f"{name}: no trip ({res['verdict']})"
    assert tr["reason"] == "sensor_inconsistent", tr
    assert t0 + 0.09 <= tr["time_s"] <= t0 + within, tr


def test_dropout_of_a_wing_at_rest_is_not_detected_and_harmless(tmp_path):
    """16 m/s: the wing has settled by 1.3 s (the observer starts at the measured positions); a frozen counter then reads the truth and stays so."""
    sc = Scenario(
        name="rest",
        gains=U19,
        speed_mps=16.0,
        ic_h_m=0.01,
        duration_s=5.0,
        faults={"dropout": [{"channel": "h", "t_s": 2.0, "ticks": 5000}]},
    )
    run, res = run_scenario(sc, tmp_path / "rest")
    assert res.get("tripped") is None
    assert res["verdict"] == "decayed"


# A hand pushing the armed wing (experiment C): the host build's hand is a stiff spring that
# holds one axis to the count while it moves the other, which is what a dead encoder looks like
# to the observer (innov.h, "Why the swing"). These pushes tripped sensor_inconsistent before
# the swing was required (times from the release; armed at 0 with the wing at rest):
TRIPPED_BEFORE = [
    (16.0, U19, 0.0, 0.05, 2.1587, 3.0, 0.1),
    (16.0, U19, 0.002, 0.1, 1.7298, 1.0, 0.05),
    (16.0, U19, 0.005, 0.15, 1.7222, 3.0, 0.3),
    (16.0, U19, -0.005, 0.15, 1.2094, 3.0, 0.05),
    (16.0, U19, 0.015, 0.02, 2.2123, 1.0, 1.0),
    (16.0, U19, 0.0, 0.05, 2.7769, 3.0, 0.05),
    (16.0, U19, 0.02, 0.0175, 1.6057, 1.0, 0.3),
    (16.0, U19, 0.01, -0.15, 1.2841, 1.0, 0.1),
    (25.0, SCH, 0.02, 0.02, 1.7967, 8.0, 0.3),
    (25.0, SCH, 0.005, 0.0175, 2.4448, 8.0, 1.0),
    (25.0, U19, 0.02, 0.05, 1.8452, 8.0, 1.0),
    (25.0, SCH, -0.01, -0.05, 1.2157, 1.0, 0.3),
    (16.0, U19, -0.005, -0.0175, 1.8742, 0.0, 1.0),
]


def _push(name, u, gains, h, a, at, hold, ramp, numeric="float", noise=(0.0, 0.0), seed=1):
    return Scenario(
        name=name,
        gains=gains,
        speed_mps=u,
        arm_at_s=0.0,
        numeric=numeric,
        noise_counts=noise,
        seed=seed,
        duration_s=at + ramp + hold + 1.5,
        push=[{"h_m": h, "alpha_rad": a, "at_s": at, "for_s": hold, "ramp_s": ramp}],
    )


def _campaign(u, gains, n, seed, numeric):
    """n random armed pushes: in plunge, in pitch and both, fast and slow, short and long holds,
    with and without encoder noise, at start times spread over the wing's phase."""
    import random

    rng = random.Random(seed)
    out = []
    for i in range(n):
        h = rng.choice([0.0, 0.0, 0.002, 0.005, -0.005, 0.01, -0.01, 0.015, 0.02, -0.02])
        a = rng.choice([0.0, 0.0, 0.0175, -0.0175, 0.05, -0.05, 0.1, -0.1])
        if h == 0.0 and a == 0.0:
            h = 0.01
        noise = rng.choice([(0.0, 0.0), (0.0, 0.0), (0.5, 0.5), (1.0, 1.0)])
        out.append(
            _push(
                f"{u:g}-{seed}-{i}",
                u,
                gains,
                h,
                a,
                round(rng.uniform(0.5, 3.0), 4),
                rng.choice([0.0, 0.5, 1.0, 3.0]),
                rng.choice([0.05, 0.1, 0.3, 0.3, 1.0]),
                numeric,
                noise,
                rng.randrange(1, 100000),
            )
        )
    return out


def test_armed_pushes_that_tripped_before_do_not_trip():
    from aeroctl.simrun import run_batch

    scs = [_push(f"before-{i}", *c) for i, c in enumerate(TRIPPED_BEFORE)]
    scs += [_push(f"before-fixed-{i}", *c, numeric="fixed") for i, c in enumerate(TRIPPED_BEFORE)]
    bad = [
        (sc.name, sc.push, r["tripped"])
        for sc, r in zip(scs, run_batch(scs))
        if r["tripped"] and r["tripped"]["reason"] == "sensor_inconsistent"
    ]
    assert not bad, bad


@pytest.mark.parametrize(
    "u,gains,numeric",
    [(16.0, U19, "float"), (25.0, SCH, "float"), (25.0, U19, "float"), (16.0, U19, "fixed"), (25.0, SCH, "fixed")],
)
def test_armed_pushes_over_many_seeds_never_trip_sensor_inconsistent(u, gains, numeric):
    from aeroctl.simrun import run_batch

    scs = _campaign(u, gains, 150, int(u) * 7 + (numeric == "fixed"), numeric)
    res = run_batch(scs)
    assert all(r["runner_exit"] == 0 for r in res)
    bad = [
        (sc.name, sc.push, sc.noise_counts, sc.seed, r["tripped"])
        for sc, r in zip(scs, res)
        if r["tripped"] and r["tripped"]["reason"] == "sensor_inconsistent"
    ]
    assert not bad, bad
    # the hand really moved the wing, and some releases were large (a stall trip after a large
    # pitch push at 25 m/s is the wing's, not the monitor's)
    assert max(r["max_abs_h_m"] for r in res) > 0.015


# A counter that dies while armed, around the same hand (released at at + ramp + hold = 1.8 s):
# before the push at rest, while the hand holds the wing, or after the release as the wing swings.
# Under the hand it cannot be told from the hand holding that axis; it trips once the hand lets
# go and the free wing swings (measured 0.10-0.16 s after the release), or within 0.3 s of dying
# on the swinging wing.
DEAD_AROUND_A_HAND = {"before-push": 0.3, "under-hand": 1.2, "after-release": 1.9}


@pytest.mark.parametrize("numeric", ["float", "fixed"])
@pytest.mark.parametrize("u,gains", [(16.0, U19), (25.0, SCH)])
@pytest.mark.parametrize("ch", ["h", "alpha"])
@pytest.mark.parametrize("when", sorted(DEAD_AROUND_A_HAND))
def test_a_counter_dead_around_a_push_trips_sensor_inconsistent(when, ch, u, gains, numeric, tmp_path):
    t_dead = DEAD_AROUND_A_HAND[when]
    sc = _push(f"dead-{ch}-{when}", u, gains, 0.01, 0.05 if ch == "h" else 0.0175, 0.5, 1.0, 0.3, numeric)
    sc.duration_s = 4.0
    sc.faults = {"dropout": [{"channel": ch, "t_s": t_dead, "ticks": 100000}]}
    _, res = run_scenario(sc, tmp_path / sc.name)
    tr = res.get("tripped")
    assert tr is not None and tr["reason"] == "sensor_inconsistent", (sc.name, res["verdict"], tr)
    release = 1.8
    assert max(t_dead, release) + 0.09 <= tr["time_s"] <= max(t_dead, release) + 0.4, tr
