"""hostsim's linear model against the reference matrices, the Python design model, the exact
ZOH discretisation, and the zero-wind frequencies of plant-model.md section 5."""

import json

import numpy as np
import pytest
import scipy.linalg

from hostsim_util import REFERENCE, write_model
from hostsim import Plant

from aeroctl.model import load_model, state_space


def linear_plant(path, u_mps=0.0, **cfg):
    p = Plant(path, servo_ideal=1, friction=0, hard_stops=0, nonlinear_cam=0, **cfg)
    p.set_airspeed(u_mps)
    return p


def test_linear_matrices_match_reference_json_at_19p06(model_path):
    ref = json.loads(REFERENCE.read_text())
    A_ref = np.array(ref["A"])
    B_ref = np.array(ref["B"]).reshape(12, 1)
    A, B = Plant(model_path).linear_matrices(ref["airspeed_mps"])
    np.testing.assert_allclose(A, A_ref, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(B, B_ref, rtol=1e-6, atol=1e-12)
    assert np.array_equal(A == 0.0, A_ref == 0.0)


@pytest.mark.parametrize("u_mps", [0.0, 3.0, 10.0, 15.33, 19.06, 25.0, 31.4])
@pytest.mark.parametrize("variant", ["default", "modified"])
def test_linear_matrices_match_python_model(model_path, tmp_path, u_mps, variant):
    # The modified rig moves every parameter the matrices use, so a key read into the wrong
    # place in either implementation shows up.
    path = (
        model_path
        if variant == "default"
        else write_model(
            tmp_path,
            semichord_m=0.15,
            span_m=0.55,
            elastic_axis_a=-0.6,
            flap_hinge_c=0.5,
            density_kg_m3=1.1,
            plunge_mass_kg=11.0,
            wing_mass_kg=2.5,
            cg_aft_of_leading_edge_m=0.1,
            pitch_inertia_kg_m2=0.07,
            plunge_stiffness_n_per_m=2500.0,
            plunge_damping_kg_per_s=20.0,
            pitch_stiffness_nm_per_rad=3.9,
            pitch_damping_kg_m2_per_s=0.05,
            jones_amplitudes="[0.16, 0.34]",
            jones_poles="[0.05, 0.31]",
            natural_freq_rad_per_s=60.0,
            damping_ratio=0.6,
        )
    )
    A_py, B_py, _, _ = state_space(load_model(path), u_mps)
    A, B = Plant(path).linear_matrices(u_mps)
    scale_A = np.abs(A_py).max()
    np.testing.assert_allclose(A, A_py, rtol=1e-6, atol=1e-12 * scale_A)
    np.testing.assert_allclose(B, np.asarray(B_py).reshape(12, 1), rtol=1e-6, atol=1e-12)


def zoh(A, B, dt):
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


@pytest.mark.parametrize("u_mps", [8.0, 19.06])
def test_linear_response_matches_exact_zoh_discretisation(model_path, u_mps):
    tick_hz = 1000.0
    p = linear_plant(model_path, u_mps, tick_hz=tick_hz, substeps=4)
    A, B = p.linear_matrices(u_mps)
    Phi, Gam = zoh(A, B, 1.0 / tick_hz)
    rng = np.random.default_rng(7)
    n = 1500
    u = np.deg2rad(rng.uniform(-3.0, 3.0, n))
    x = np.zeros(12)
    x[0], x[1], x[4] = 2e-3, 0.02, -0.1
    p.set_state(x)
    X_sim = np.zeros((n, 12))
    X_ref = np.zeros((n, 12))
    for k in range(n):
        p.write_flap_rad(u[k])
        p.step()
        X_sim[k] = p.state()
        x = Phi @ x + Gam[:, 0] * u[k]
        X_ref[k] = x
    scale = np.abs(X_ref).max(axis=0)
    err = np.abs(X_sim - X_ref).max(axis=0)
    assert np.all(err <= 1e-6 * scale), err / scale
    # The comparison means something: the input moved every state.
    assert np.all(scale > 0.0)


def poles_from_trace(y, dt, order):
    """Continuous poles of a noise-free free response by least-squares linear prediction."""
    rows = np.array([y[k - order : k][::-1] for k in range(order, len(y))])
    coef, *_ = np.linalg.lstsq(rows, y[order:], rcond=None)
    z = np.roots(np.concatenate([[1.0], -coef]))
    return np.log(z.astype(complex)) / dt


def test_free_decay_at_zero_wind_shows_coupled_modes(model_path):
    p = linear_plant(model_path, 0.0)
    x = np.zeros(12)
    x[0], x[1] = 0.01, 0.0875
    p.set_state(x)
    X = p.run(8000)
    dt = 0.01
    for trace in (X[::10, 0], X[::10, 1]):
        lam = poles_from_trace(trace, dt, 4)
        f_hz = np.sort(np.abs(lam[lam.imag > 0]) / (2 * np.pi))
        assert len(f_hz) == 2
        assert f_hz[0] == pytest.approx(1.146, abs=0.01)
        assert f_hz[1] == pytest.approx(2.446, abs=0.01)


def _static_aero_loads(A, B, alpha):
    """Plunge and pitch accelerations of a wing held at (0, alpha) in steady flow (every lag
    state at its equilibrium zeta = q / p), minus the structural part: the static aero loads."""
    x = np.zeros(12)
    x[1] = alpha
    for i in range(2):
        p = -A[6 + 3 * i, 6 + 3 * i]
        x[6 + 3 * i : 9 + 3 * i] = x[0:3] / p
    return (A @ x)[3:5]


@pytest.mark.parametrize("amplitudes", ["[0.165, 0.335]", "[0.2, 0.4]", "[0.1, 0.3]"])
def test_steady_lift_does_not_depend_on_the_jones_amplitudes(model_path, tmp_path, amplitudes):
    """C(0) = 1 for any amplitudes only with the constant term 1 - sum A_i (it was 0.5, right
    only when the amplitudes sum to 0.5). Both implementations, and they agree."""
    path = write_model(tmp_path, jones_amplitudes=amplitudes)
    ref = _static_aero_loads(*Plant(model_path).linear_matrices(20.0), 0.05)
    A, B = Plant(path).linear_matrices(20.0)
    np.testing.assert_allclose(_static_aero_loads(A, B, 0.05), ref, rtol=1e-9)
    A_py, B_py, _, _ = state_space(load_model(path), 20.0)
    np.testing.assert_allclose(A, A_py, rtol=1e-6, atol=1e-12 * np.abs(A_py).max())
