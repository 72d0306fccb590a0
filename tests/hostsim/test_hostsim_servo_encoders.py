"""hostsim's servo (rate limit, frame hold, travel, quantisation, pulse calibration) and
encoders (quantisation, wrap, noise, glitch, dropout)."""

import numpy as np
import pytest

from hostsim import ENC_PITCH, ENC_PLUNGE, FLAG_SERVO_RATE, FLAG_SERVO_TRAVEL, Plant


def flap_trace(p, cmds):
    beta, latched = [], []
    for c in cmds:
        p.write_flap_rad(c)
        p.step()
        beta.append(p.state()[2])
        latched.append(p.servo_command_rad())
    return np.array(beta), np.array(latched)


def test_step_command_is_rate_limited_to_4p75_rad_s(model_path):
    n = 300
    step = np.full(n, np.deg2rad(20.0))
    beta, _ = flap_trace(Plant(model_path), step)
    slope = np.abs(np.diff(beta)) * 1000.0
    assert slope.max() <= 4.75 * (1 + 1e-12)
    assert slope.max() > 4.74  # the limit is reached, not just respected
    assert beta[-1] == pytest.approx(np.deg2rad(20.0), abs=1e-4)
    # Without the servo limits the same step moves faster than the limit.
    beta_ideal, _ = flap_trace(Plant(model_path, servo_ideal=1), step)
    assert (np.abs(np.diff(beta_ideal)) * 1000.0).max() > 5.0


def test_rate_flag_is_raised_while_limited(model_path):
    p = Plant(model_path)
    p.write_flap_rad(np.deg2rad(20.0))
    seen = 0
    for _ in range(100):
        p.step()
        seen |= p.flags()
    assert seen & FLAG_SERVO_RATE


@pytest.mark.parametrize("frame_hz", [50.0, 200.0])
def test_command_changes_only_at_frame_edges(model_path, frame_hz):
    p = Plant(model_path, pwm_frame_hz=frame_hz)
    n = 200
    cmds = np.deg2rad(0.1 * np.arange(1, n + 1))  # a new command every 1 ms tick
    _, latched = flap_trace(p, cmds)
    period = int(round(1000.0 / frame_hz))
    # Step j covers [j, j + 1) ms; the edge at j = m * period latches the command written
    # before that step.
    expect = cmds[(np.arange(n) // period) * period]
    np.testing.assert_allclose(latched, expect, atol=np.deg2rad(0.008) + 1e-15)
    changes = np.flatnonzero(np.diff(latched)) + 1
    assert np.all(changes % period == 0)


def test_333_hz_frames_latch_once_per_frame(model_path):
    p = Plant(model_path, pwm_frame_hz=333.0)
    n = 999
    _, latched = flap_trace(p, np.deg2rad(0.01 * np.arange(1, n + 1)))
    changes = np.flatnonzero(np.diff(latched)) + 1
    assert len(changes) + 1 == 333
    assert set(np.diff(changes)) <= {3, 4}


def test_travel_limit_and_quantisation_and_pulse_calibration(model_path):
    p = Plant(model_path)
    p.write_pulse_us(1500.0 + 10.0 * 40.0)  # 40 deg asked
    p.step(2000)
    assert p.servo_command_rad() == pytest.approx(np.deg2rad(32.0), abs=1e-15)
    assert p.latched_flags() & FLAG_SERVO_TRAVEL
    assert np.abs(p.run(500)[:, 2]).max() <= np.deg2rad(32.0) + 1e-15
    q = Plant(model_path)
    q.write_pulse_us(1500.0 - 10.0 * 1.00999)  # -1.00999 deg -> -63 steps of 0.016 deg
    q.step(1)
    assert q.servo_command_rad() == pytest.approx(np.deg2rad(-63 * 0.016), abs=1e-15)
    q.write_flap_rad(np.deg2rad(0.007))  # below half a step: rounds to zero
    q.step(20)
    assert q.servo_command_rad() == 0.0


@pytest.mark.parametrize("servo_ideal", [0, 1])
def test_the_last_write_before_an_edge_wins_whether_pulse_or_angle(model_path, servo_ideal):
    """A pulse width and a flap angle written between two frame edges: the edge latches the
    later one (the pulse is converted only where it is latched), and a pulse latches the
    angle its calibration gives (10 us per degree about 1500 us)."""
    deg = np.deg2rad
    for writes, expect in (
        ([("pulse", 1500.0 + 10.0 * 2.0), ("rad", deg(-1.1))], deg(-1.1)),
        ([("rad", deg(-1.1)), ("pulse", 1500.0 + 10.0 * 2.0)], deg(2.0)),
        ([("pulse", 1500.0 - 10.0 * 3.0), ("pulse", 1500.0 + 10.0 * 0.5)], deg(0.5)),
    ):
        p = Plant(model_path, servo_ideal=servo_ideal)
        p.step(1)  # past the edge at t = 0: the next latches at 20 ms (50 Hz frames)
        for kind, v in writes:
            (p.write_pulse_us if kind == "pulse" else p.write_flap_rad)(v)
        p.step(20 if not servo_ideal else 1)
        # (quantised to the servo's 0.016 deg steps, half away from zero, unless ideal)
        steps = np.rad2deg(expect) / 0.016
        want = expect if servo_ideal else deg(np.copysign(np.floor(abs(steps) + 0.5), steps) * 0.016)
        assert p.servo_command_rad() == pytest.approx(want, abs=1e-12)


def test_encoders_are_rounded_counts_wrapping_at_16_bits(model_path):
    p = Plant(model_path, hard_stops=0)
    res_h, res_a = p.encoder_resolution()
    assert res_h == 1e-5 and res_a == pytest.approx(2 * np.pi / 10000)
    assert p.encoders() == (0, 0)
    for h, a in [(1.23456e-3, 0.01), (-5.4e-5, -0.3), (0.0123449, 0.00031)]:
        x = np.zeros(12)
        x[0], x[1] = h, a
        p.set_state(x)
        c = p.encoders()
        assert c[0] == round(h / res_h) % 65536
        assert c[1] == round(a / res_a) % 65536
    assert p.encoders()[1] == 0  # 0.00031 rad is 0.49 counts


def test_encoder_noise_is_seeded_gaussian(model_path):
    def counts(seed, n=4000):
        p = Plant(model_path, encoder_noise_counts=(2.0, 0.5), noise_seed=seed)
        out = []
        for _ in range(n):
            p.step()
            out.append(p.encoders())
        c = np.array(out, dtype=np.int64)
        return np.where(c >= 32768, c - 65536, c)

    a, b, c = counts(1), counts(1), counts(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.std(a[:, 0]) == pytest.approx(np.sqrt(2.0**2 + 1 / 12), rel=0.05)
    assert abs(np.mean(a[:, 0])) < 0.15
    assert 0.3 < np.std(a[:, 1]) < 0.8


def moving_plant(model_path):
    p = Plant(model_path, servo_ideal=1, friction=0)
    x = np.zeros(12)
    x[0], x[1] = 0.01, 0.05
    p.set_state(x)
    return p


def record(p, n):
    out, truth = [], []
    res = p.encoder_resolution()
    for _ in range(n):
        p.step()
        out.append(p.encoders())
        s = p.state()
        truth.append((round(s[0] / res[0]) % 65536, round(s[1] / res[1]) % 65536))
    return np.array(out), np.array(truth)


def test_encoder_glitch_adds_jump_for_its_window(model_path):
    p = moving_plant(model_path)
    p.inject_glitch(ENC_PITCH, 100, 500, 3)
    p.inject_glitch(ENC_PLUNGE, 200, -7, 0)  # permanent
    got, truth = record(p, 300)
    tick = np.arange(1, 301)
    d_pitch = (got[:, 1] - truth[:, 1]) % 65536
    d_plunge = (got[:, 0] - truth[:, 0]) % 65536
    assert np.all(d_pitch[(tick >= 100) & (tick < 103)] == 500)
    assert np.all(d_pitch[(tick < 100) | (tick >= 103)] == 0)
    assert np.all(d_plunge[tick >= 200] == 65536 - 7)
    assert np.all(d_plunge[tick < 200] == 0)


def test_encoder_dropout_freezes_the_counter(model_path):
    p = moving_plant(model_path)
    p.inject_dropout(ENC_PLUNGE, 50, 10)
    got, truth = record(p, 100)
    tick = np.arange(1, 101)
    frozen = (tick >= 50) & (tick < 60)
    assert np.all(got[frozen, 0] == got[tick == 49, 0])
    assert np.any(truth[frozen, 0] != got[tick == 49, 0])  # the wing kept moving
    assert np.array_equal(got[~frozen, 0], truth[~frozen, 0])
    assert np.array_equal(got[:, 1], truth[:, 1])
