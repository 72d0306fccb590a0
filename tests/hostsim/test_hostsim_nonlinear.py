"""hostsim's nonlinear effects: Coulomb friction with stiction, cam, hard stops, stall flag,
gust and impulse disturbances, airspeed profiles, model-file errors."""

import numpy as np
import pytest

from hostsim_util import write_model
from hostsim import (
    FLAG_STALL,
    FLAG_STICK_PITCH,
    FLAG_STICK_PLUNGE,
    FLAG_STOP_PITCH,
    FLAG_STOP_PLUNGE,
    PROFILE_STEPS,
    HostsimError,
    Plant,
)


def peaks(y):
    """Values of the strict positive local maxima of a sampled trace."""
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > 0))
    return y[i + 1]


@pytest.mark.parametrize(
    "axis, fc_key, fc, k, x0",
    [
        (0, "plunge_coulomb_n", 2.0, 2844.4, 0.02),
        (1, "pitch_coulomb_nm", 0.02, 3.43, 0.15),
    ],
)
def test_coulomb_friction_decays_linearly_and_sticks_off_zero(decoupled_model, axis, fc_key, fc, k, x0):
    other = "pitch_coulomb_nm" if axis == 0 else "plunge_coulomb_n"
    p = Plant(decoupled_model(**{fc_key: fc, other: 0.0}), servo_ideal=1)
    x = np.zeros(12)
    x[axis] = x0
    p.set_state(x)
    X = p.run(8000)
    y = X[:, axis]
    pk = peaks(y)
    assert len(pk) >= 4
    drops = -np.diff(pk)
    np.testing.assert_allclose(drops, 4.0 * fc / k, rtol=0.02)
    # Comes to rest off zero, inside the stiction band, and stays there without chatter.
    tail = X[-2000:, :]
    assert np.all(tail[:, 3 + axis] == 0.0)
    assert np.ptp(tail[:, axis]) == 0.0
    assert 0.0 < abs(y[-1]) <= fc / k * (1 + 1e-9)
    assert p.flags() & (FLAG_STICK_PLUNGE if axis == 0 else FLAG_STICK_PITCH)


def test_friction_off_option_ignores_the_magnitudes(decoupled_model):
    p = Plant(decoupled_model(plunge_coulomb_n=2.0), servo_ideal=1, friction=0)
    x = np.zeros(12)
    x[0] = 0.02
    p.set_state(x)
    X = p.run(3000)
    np.testing.assert_allclose(peaks(X[:, 0]), 0.02, rtol=1e-4)  # undamped


def test_stuck_axis_breaks_away_when_force_exceeds_friction(decoupled_model):
    p = Plant(decoupled_model(plunge_coulomb_n=2.0), servo_ideal=1)
    p.add_impulse(0.1, 1.0, 1.5)  # below F_c: stays put
    p.add_impulse(0.5, 0.6, 1.0)  # together 2.5 N > F_c: slides
    X = p.run(1000)
    assert np.all(X[:490, 0] == 0.0)
    assert X[700, 0] > 0.0
    # Quasi-static: the spring holds at (2.5 - 2.0)/k at most once it sticks again.
    assert X[:, 0].max() < 2.0 * 2.5 / 2844.4


def test_nonlinear_cam_static_deflection_solves_cam_polynomial(decoupled_model):
    k0, poly = 2.82, [1.0, -22.1, 1315.5, -8580.0, 17289.7]
    moment = 0.3
    p = Plant(decoupled_model(pitch_damping_kg_m2_per_s=0.5), servo_ideal=1, nonlinear_cam=1)
    p.add_impulse(0.0, 100.0, 0.0, moment)
    X = p.run(20000)
    # k0 * sum(poly_i a^i) * a = moment, smallest positive root
    c = np.polynomial.polynomial.Polynomial([0.0] + [k0 * q for q in poly]) - moment
    roots = [r.real for r in c.roots() if abs(r.imag) < 1e-12 and r.real > 0]
    assert X[-1, 1] == pytest.approx(min(roots), rel=1e-6)
    # The linear cam gives a different answer: the option is doing something.
    assert abs(min(roots) - moment / 3.43) > 0.005


def test_hard_stops_hold_plunge_and_pitch_and_raise_flags(decoupled_model):
    p = Plant(decoupled_model(plunge_damping_kg_per_s=5.0), servo_ideal=1)
    p.add_impulse(0.0, 0.5, 400.0, -3.0)
    X = p.run(600)
    assert X[:, 0].max() == pytest.approx(0.04, abs=1e-12)
    assert X[:, 1].min() == pytest.approx(-np.deg2rad(28.0), abs=1e-12)
    assert p.latched_flags() & FLAG_STOP_PLUNGE and p.latched_flags() & FLAG_STOP_PITCH
    # Inelastic: it leaves the stop slower than it would have hit it from 0.04 m free.
    q = Plant(decoupled_model(plunge_damping_kg_per_s=5.0), servo_ideal=1, hard_stops=0)
    q.add_impulse(0.0, 0.5, 400.0, -3.0)
    assert q.run(600)[:, 0].max() > 0.1


@pytest.mark.parametrize("alpha_deg, stalled", [(12.9, False), (13.1, True), (-14.9, False), (-15.1, True)])
def test_stall_flag_at_plus13_minus15_deg(decoupled_model, alpha_deg, stalled):
    p = Plant(decoupled_model(), servo_ideal=1)
    x = np.zeros(12)
    x[1] = np.deg2rad(alpha_deg)
    p.set_state(x)
    p.step()
    assert bool(p.flags() & FLAG_STALL) == stalled


def test_impulse_gives_momentum_force_times_duration(decoupled_model):
    p = Plant(decoupled_model(), servo_ideal=1)
    p.add_impulse(0.010, 0.002, 50.0, 0.2)
    X = p.run(13)
    assert X[-1, 3] == pytest.approx(50.0 * 0.002 / 12.387, rel=1e-2)
    assert X[-1, 4] == pytest.approx(0.2 * 0.002 / 0.065, rel=1e-2)
    assert np.all(X[:9, :] == 0.0)  # step 9 ends at t0: its last RK4 stage sees the pulse


def test_upward_gust_lifts_the_wing_and_pitches_nose_down_linearly(model_path):
    def run(peak):
        p = Plant(model_path, servo_ideal=1)
        p.set_airspeed(10.0)
        p.add_gust(0.05, 0.1, peak)
        return p.run(400)

    X1, X2 = run(0.5), run(1.0)
    assert np.all(X1[:50] == 0.0)
    k = 50 + np.argmax(np.abs(X1[50:, 0]) > 1e-6)
    assert X1[k, 0] < 0.0  # h positive down: lift up moves it up
    assert X1[60, 1] < 0.0  # lift aft of the elastic axis: nose down
    np.testing.assert_allclose(X2, 2.0 * X1, rtol=1e-9, atol=1e-15)


def test_airspeed_profile_linear_ramp_and_steps(model_path):
    p = Plant(model_path)
    p.set_airspeed_profile([0.0, 1.0], [0.0, 20.0])
    p.step(500)
    assert p.airspeed() == pytest.approx(10.0)
    p.step(1000)
    assert p.airspeed() == pytest.approx(20.0)
    q = Plant(model_path)
    q.set_airspeed_profile([0.0, 0.2, 0.4], [5.0, 10.0, 0.0], mode=PROFILE_STEPS)
    seen = []
    for _ in range(600):
        q.step()
        seen.append(q.airspeed())
    assert seen[100] == 5.0 and seen[300] == 10.0 and seen[500] == 0.0
    with pytest.raises(HostsimError):
        q.set_airspeed_profile([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(HostsimError):
        q.set_airspeed_profile([0.0], [-1.0])


def test_airspeed_changes_the_dynamics(model_path):
    # Above the linear flutter speed (15.33 m/s) the free response grows, below it decays.
    def growth(u):
        p = Plant(model_path, servo_ideal=1, hard_stops=0)
        p.set_airspeed(u)
        x = np.zeros(12)
        x[1] = 0.01
        p.set_state(x)
        a = np.abs(p.run(6000)[:, 1])
        return a[-1000:].max() / a[:1000].max()

    assert growth(14.8) < 1.0 < growth(15.9)


@pytest.mark.parametrize(
    "drop", ["semichord_m", "pulse_neutral_us", "jones_poles", "plunge_m_per_count", "stall_negative_deg"]
)
def test_missing_key_is_an_error_naming_the_key(tmp_path, drop):
    path = write_model(tmp_path, drop=[drop])
    with pytest.raises(HostsimError, match=rf"missing key \[\w+\] {drop}$"):
        Plant(path)


@pytest.mark.parametrize(
    "key, value, msg",
    [
        ("span_m", '"wide"', "must be a number"),
        ("plunge_mass_kg", -1.0, "must be > 0"),
        ("jones_poles", "[0.3]", "must have 2 entries"),
        ("elastic_axis_a", 1.5, r"must be in \(-1, 1\)"),
        ("pwm_frame_hz", 400.0, "must be in 50..333"),
    ],
)
def test_wrong_key_is_an_error_naming_the_key(tmp_path, key, value, msg):
    path = write_model(tmp_path, **{key: value})
    with pytest.raises(HostsimError, match=rf"{key}: {msg}"):
        Plant(path)


def test_unreadable_model_and_bad_config_are_errors(tmp_path, model_path):
    with pytest.raises(HostsimError, match="model file"):
        Plant(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[geometry\n")
    with pytest.raises(HostsimError, match="line 1"):
        Plant(tmp_path / "bad.toml")
    with pytest.raises(HostsimError, match="substeps"):
        Plant(model_path, substeps=0)
    with pytest.raises(HostsimError, match="pwm_frame_hz"):
        Plant(model_path, pwm_frame_hz=40.0)
