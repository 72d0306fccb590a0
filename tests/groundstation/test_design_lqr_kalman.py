"""Design math: the LQR gain solves its DARE, the observer is the dlqe predictor and faster."""

import math

import numpy as np
import pytest

from aeroctl.design import apply_weight_overrides, default_weights, design_point, load_weights, process_noise_discrete
from aeroctl.errors import UserError
from aeroctl.gainset import STATE_NAMES
from aeroctl.model import STATE_NAMES_8, STATE_NAMES_12, load_model, state_space
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT


@pytest.fixture(scope="module")
def rig():
    return load_model(DEFAULT_MODEL)


@pytest.fixture(scope="module")
def d19(rig):
    return design_point(rig, 19.06)


def test_state_contract_matches_the_model():
    assert STATE_NAMES[12] == STATE_NAMES_12
    assert STATE_NAMES[8] == STATE_NAMES_8


def test_lqr_gain_satisfies_the_discrete_riccati_equation(d19):
    Phi, G, Q, R, S, K = d19.Phi, d19.Gamma, d19.Q, d19.R, d19.S, d19.K
    M = R + G.T @ S @ G
    resid = Phi.T @ S @ Phi - S - Phi.T @ S @ G @ np.linalg.solve(M, G.T @ S @ Phi) + Q
    assert np.max(np.abs(resid)) <= 1e-8 * np.max(np.abs(S))
    assert np.allclose(K, np.linalg.solve(M, G.T @ S @ Phi), rtol=1e-9, atol=0)
    assert np.all(np.abs(np.linalg.eigvals(Phi - G @ K)) < 1)


def test_observer_gain_is_the_predictor_form(d19):
    Phi, C, P, RN, QN, L = d19.Phi, d19.C, d19.P, d19.RN, d19.QN, d19.L
    Lp = Phi @ P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    assert np.allclose(L, Lp, rtol=1e-8, atol=1e-12 * np.max(np.abs(L)))
    # P is the prediction covariance: it solves the filter DARE.
    resid = Phi @ P @ Phi.T - P - Phi @ P @ C.T @ np.linalg.solve(C @ P @ C.T + RN, C @ P @ Phi.T) + QN
    assert np.max(np.abs(resid)) <= 1e-8 * np.max(np.abs(P))
    # ... and not the filter (measurement-update) gain P C' (C P C' + R)^-1.
    Lf = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    assert not np.allclose(L, Lf, rtol=1e-3)


def test_observer_poles_inside_unit_circle_and_faster_than_regulator(d19):
    assert np.all(np.abs(d19.observer_poles) < 1)
    assert 3.0 <= d19.observer_speed_ratio <= 4.5

    # the observer's slowest oscillatory pole decays faster than the regulator's
    def slowest(z):
        s = np.log(z.astype(complex)) * 1000.0
        s = s[np.abs(s.imag) > 1e-6]
        return np.min(-s.real)

    assert slowest(d19.observer_poles) > slowest(d19.regulator_poles)


def test_measurement_noise_is_one_encoder_count_squared(rig, d19):
    assert d19.RN[0, 0] == pytest.approx(1e-10)
    assert d19.RN[1, 1] == pytest.approx((2 * math.pi / 10000) ** 2)


def test_van_loan_process_noise_matches_first_order_for_small_dt(rig):
    A, *_ = state_space(rig, 19.06)
    W = np.diag([0, 0, 0, 1e-6, 3e-2, 0] + [0] * 6)
    QN = process_noise_discrete(A, W, 1e-5)
    assert np.allclose(QN, W * 1e-5, rtol=0, atol=1e-3 * 3e-2 * 1e-5)


def test_default_weights_follow_brysons_rule(rig):
    w = default_weights(rig)
    Q = w.Q(STATE_NAMES_12)
    assert Q[0, 0] == pytest.approx(1 / 0.005**2)
    assert Q[1, 1] == pytest.approx(1 / rig.pitch_travel_rad**2)
    assert Q[2, 2] == pytest.approx(1 / math.radians(32) ** 2)
    assert w.R()[0, 0] == pytest.approx(1 / math.radians(32) ** 2)
    assert np.all(np.diag(Q)[3:] == 0)


def test_weights_file_paper_equals_defaults(rig):
    w = load_weights(REPO_ROOT / "gains" / "weights" / "paper.toml", default_weights(rig))
    d = default_weights(rig)
    assert w.largest == pytest.approx(d.largest)
    assert w.process_psd == pytest.approx(d.process_psd)
    assert w.input_largest_rad == pytest.approx(d.input_largest_rad)


def test_weight_overrides_change_the_gain_and_reject_unknown_names(rig, d19):
    w = apply_weight_overrides(default_weights(rig), {"h": 0.04})
    d = design_point(rig, 19.06, weights=w)
    assert not np.allclose(d.K, d19.K)
    with pytest.raises(UserError, match="unknown weight name 'hh'"):
        apply_weight_overrides(default_weights(rig), {"hh": 1.0})
    with pytest.raises(UserError, match="must be a number > 0"):
        apply_weight_overrides(default_weights(rig), {"h": -1.0})


def test_bad_weights_file_is_refused(rig, tmp_path):
    p = tmp_path / "w.toml"
    p.write_text("[largest]\nh = 'x'\n")
    with pytest.raises(UserError, match="weights file .*largest h must be a number"):
        load_weights(p, default_weights(rig))
