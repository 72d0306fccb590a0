"""Aeroelastic identification at airspeed (PO-MOESP) against known systems and the model."""

import math
import subprocess
import sys

import numpy as np
import pytest
from aeroctl.errors import UserError
from aeroctl.flutter import sweep
from aeroctl.ident_aero import IORecord, identify_aero, load_io_record, po_moesp
from aeroctl.margin import zw_margin
from aeroctl.model import load_model, state_space
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT
from aeroctl.simrun import Scenario, run_scenario

pytestmark = pytest.mark.slow


OPEN_LOOP = str(REPO_ROOT / "gains" / "sets" / "openloop-1-13.toml")


def model_modes(rig, U):
    """(frequency [Hz], damping ratio) of the model's two aeroelastic modes at U."""
    A, *_ = state_space(rig, U)
    lam = np.linalg.eigvals(A)
    lam = lam[(lam.imag > 0.5) & (np.abs(lam) < 2 * math.pi * 5)]
    return sorted((abs(x) / (2 * math.pi), -x.real / abs(x)) for x in lam)


def excited_run(tmp, U, seed=1):
    sc = Scenario(
        name=f"id-{U:g}",
        gains=OPEN_LOOP,
        speed_mps=U,
        duration_s=30.2,
        noise_counts=(1.0, 1.0),
        seed=seed,
        excite=[dict(kind="prbs", t_s=0.1, duration_s=30.0, amplitude_rad=math.radians(3), bit_ticks=50, seed=1)],
    )
    run_scenario(sc, tmp)
    return tmp


def test_po_moesp_recovers_the_modes_of_a_known_two_mode_system():
    dt, rng = 0.01, np.random.default_rng(3)
    poles = [(-0.5 + 2j * math.pi * 1.3), (-1.2 + 2j * math.pi * 2.4)]
    A = np.zeros((4, 4))
    for k, s in enumerate(poles):
        z = np.exp(s * dt)
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[z.real, -z.imag], [z.imag, z.real]]
    B = np.array([[1.0], [0.3], [0.5], [-0.2]])
    C = np.array([[1.0, 0.2, 0.4, 0.0], [0.0, 1.0, 0.3, 0.8]])
    u = np.sign(rng.standard_normal((3000, 1)))
    x = np.zeros(4)
    y = np.zeros((3000, 2))
    for k in range(3000):
        y[k] = C @ x
        x = A @ x + B[:, 0] * u[k, 0]
    Ah, _, _ = po_moesp(u, y, 4, 10)
    s = np.sort_complex(np.log(np.linalg.eigvals(Ah).astype(complex)) / dt)
    s = s[s.imag > 0]
    for got, want in zip(sorted(s, key=abs), poles):
        assert abs(got - want) / abs(want) < 1e-6


def test_zw_margin_is_zero_at_the_models_flutter_speed_and_falls_towards_it():
    rig = load_model(DEFAULT_MODEL)
    uf = sweep(rig).flutter_speed_mps

    def F(U):
        A, *_ = state_space(rig, U)
        lam = np.linalg.eigvals(A)
        lam = sorted(lam[(lam.imag > 0.5) & (np.abs(lam) < 30)], key=abs)
        return zw_margin(-lam[0].real, lam[0].imag, -lam[1].real, lam[1].imag)

    f6, f10, f13 = F(6.0), F(10.0), F(13.0)
    assert f6 > f10 > f13 > 0
    assert abs(F(uf)) < 1e-3 * f6


@pytest.fixture(scope="module")
def runs_6_10(tmp_path_factory):
    base = tmp_path_factory.mktemp("aero")
    return {U: excited_run(base / f"U{U:g}", U) for U in (6.0, 10.0)}


@pytest.mark.parametrize("U", [6.0, 10.0])
def test_identified_damping_matches_the_models_eigenvalues_within_10_percent(runs_6_10, U):
    rig = load_model(DEFAULT_MODEL)
    rec = load_io_record(runs_6_10[U])
    assert rec.zero_feedback and rec.excited and abs(rec.airspeed_mps - U) < 1e-9
    res = identify_aero(rec, rig.rho)
    assert not res.closed_loop
    want = model_modes(rig, U)
    assert len(res.modes) == 2
    for m, (f, z) in zip(sorted(res.modes, key=lambda m: m.freq_hz), want):
        assert abs(m.freq_hz - f) / f < 0.02
        assert abs(m.zeta - z) / z < 0.10, (U, m.zeta, z)
        lo, hi = m.zeta_ci
        assert lo < m.zeta < hi and hi - lo < 0.5 * m.zeta


def test_identify_at_airspeed_says_so_and_warns_when_a_structural_fit_is_asked(runs_6_10):
    run = str(runs_6_10[6.0])
    aero = subprocess.run([sys.executable, "-m", "aeroctl", "identify", run], capture_output=True, text=True)
    assert aero.returncode == 0, aero.stderr
    assert "aeroelastic modes at 6.00 m/s" in aero.stdout and "PO-MOESP" in aero.stdout
    assert aero.stdout.count("mode ") >= 2 and "warning" not in aero.stderr
    st = subprocess.run(
        [sys.executable, "-m", "aeroctl", "identify", run, "--method", "structural"], capture_output=True, text=True
    )
    assert "warning: structural fit asked for at 6.00 m/s" in st.stderr
    assert "structural free-decay fit at 6.00 m/s" in st.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "aeroctl", "identify", run, "--out", "x.toml"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_identify_at_zero_wind_stays_the_structural_fit(tmp_path):
    sc = Scenario(
        name="zero", open_loop=True, speed_mps=0.0, ic_h_m=0.0, ic_alpha_rad=0.08, duration_s=8.0, friction="none"
    )
    run_scenario(sc, tmp_path)
    r = subprocess.run([sys.executable, "-m", "aeroctl", "identify", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "structural free-decay fit (zero wind)" in r.stdout and "warning" not in r.stderr


def test_excitation_is_refused_for_a_run_that_never_arms():
    sc = Scenario(
        name="x",
        open_loop=True,
        speed_mps=6.0,
        excite=[dict(kind="prbs", t_s=0.1, duration_s=1.0, amplitude_rad=0.02, bit_ticks=50, seed=1)],
    )
    with pytest.raises(UserError, match="armed"):
        sc.validate()


def test_a_record_without_motion_is_refused():
    t = np.arange(0, 20, 0.001)
    rec = IORecord(t, np.zeros_like(t), np.zeros((len(t), 2)), 6.0, True, "x", "still", zero_feedback=True)
    with pytest.raises(UserError, match="nothing to identify"):
        identify_aero(rec, 1.225)


def test_a_free_decay_at_airspeed_gives_both_modes_output_only(tmp_path):
    rig = load_model(DEFAULT_MODEL)
    sc = Scenario(
        name="decay",
        open_loop=True,
        speed_mps=10.0,
        ic_alpha_rad=math.radians(5),
        duration_s=12.0,
        noise_counts=(1.0, 1.0),
    )
    run_scenario(sc, tmp_path)
    rec = load_io_record(tmp_path)
    assert not rec.excited and not rec.armed
    res = identify_aero(rec, rig.rho)
    assert "output only" in res.method and not res.closed_loop
    for m, (f, z) in zip(sorted(res.modes, key=lambda m: m.freq_hz), model_modes(rig, 10.0)):
        assert abs(m.freq_hz - f) / f < 0.02 and abs(m.zeta - z) / z < 0.10, (m, f, z)
