"""identify recovers known damping and friction from hostsim free decays (within 5 %)."""

import math

import numpy as np
import pytest

from aeroctl.identify import Record, identify
from aeroctl.model import load_model
from identify_sim import DECOUPLED, MODEL, rig_file, simulate_decay  # noqa: F401 (fixture)


pytestmark = pytest.mark.slow


def run_identify(path, h0=0.0, alpha0=0.0, duration_s=20.0, damping_model="auto", **config):
    t, h, al = simulate_decay(path, h0, alpha0, duration_s, **config)
    return identify(Record(t, h, al, str(path)), load_model(path), damping_model=damping_model)


def close(x, ref, tol=0.05):
    return abs(x - ref) <= tol * abs(ref)


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_viscous_pitch_decay_recovers_damping_ratio_and_says_viscous(rig_file, noise):
    c_a, k_a, I_a = 0.036, 3.43, 0.065
    path = rig_file(**{**DECOUPLED, "pitch_damping_kg_m2_per_s": c_a})
    r = run_identify(path, alpha0=0.0875, encoder_noise_counts=(noise, noise))
    assert r.kind == "pitch" and r.damping_model == "viscous"
    ax = r.axes["pitch"]
    zeta_true = c_a / (2 * math.sqrt(k_a * I_a))
    assert close(ax.zeta, zeta_true), (ax.zeta, zeta_true)
    assert close(ax.viscous, c_a)
    fd = math.sqrt(k_a / I_a) * math.sqrt(1 - zeta_true**2) / (2 * math.pi)
    assert abs(ax.freq_hz - fd) < 0.01
    assert ax.fits["exponential"].rms < ax.fits["linear"].rms
    assert r.estimates() == {"structure.pitch_damping_kg_m2_per_s": ax.viscous, "friction.pitch_coulomb_nm": 0.0}


def test_viscous_plunge_decay_recovers_damping_ratio(rig_file):
    c_h, k_h, m_T = 15.0, 2844.4, 12.387
    path = rig_file(**{**DECOUPLED, "plunge_damping_kg_per_s": c_h})
    r = run_identify(path, h0=0.01)
    assert r.kind == "plunge" and r.damping_model == "viscous"
    assert close(r.axes["plunge"].zeta, c_h / (2 * math.sqrt(k_h * m_T)))
    assert close(r.estimates()["structure.plunge_damping_kg_per_s"], c_h)


def test_coulomb_plunge_decay_recovers_friction_and_says_coulomb(rig_file):
    F, k_h = 2.0, 2844.4
    path = rig_file(**{**DECOUPLED, "plunge_coulomb_n": F})
    r = run_identify(path, h0=0.01, duration_s=5.0)
    assert r.kind == "plunge" and r.damping_model == "coulomb"
    ax = r.axes["plunge"]
    assert close(ax.amp_loss_per_cycle, 4 * F / k_h)
    assert close(ax.coulomb, F)
    assert ax.fits["linear"].rms < ax.fits["exponential"].rms
    assert r.estimates() == {"structure.plunge_damping_kg_per_s": 0.0, "friction.plunge_coulomb_n": ax.coulomb}


def test_coulomb_pitch_with_plunge_restrained_by_a_stiff_spring(rig_file):
    """Full rig with air, plunge made 350x stiffer: pitch is the one free axis."""
    Mc = 0.01
    path = rig_file(
        plunge_stiffness_n_per_m=1.0e6, pitch_damping_kg_m2_per_s=0.0, plunge_damping_kg_per_s=0.0, pitch_coulomb_nm=Mc
    )
    r = run_identify(path, alpha0=0.0875, duration_s=10.0)
    assert r.kind == "pitch" and r.damping_model == "coulomb"
    assert r.energy_ratio < 0.01
    assert close(r.axes["pitch"].coulomb, Mc)


def test_mixed_damping_recovers_both_mechanisms(rig_file):
    c_a, Mc = 0.02, 0.004
    path = rig_file(**{**DECOUPLED, "pitch_damping_kg_m2_per_s": c_a, "pitch_coulomb_nm": Mc})
    r = run_identify(path, alpha0=0.0875, damping_model="mixed")
    est = r.estimates()
    assert close(est["structure.pitch_damping_kg_m2_per_s"], c_a), est
    assert close(est["friction.pitch_coulomb_nm"], Mc), est
    # Each pure model alone is biased: the exponential fit absorbs the friction as damping.
    assert r.axes["pitch"].viscous > 1.1 * c_a


def test_coupled_decay_gives_both_modes_and_both_damping_coefficients(rig_file):
    path = rig_file(plunge_damping_kg_per_s=20.0, pitch_damping_kg_m2_per_s=0.05)
    r = run_identify(path, h0=0.01, alpha0=0.05, duration_s=15.0)
    assert r.kind == "coupled" and r.coupled.better == "viscous"
    c = r.coupled
    fm = np.array(c.model_freqs_hz)
    # The default rig's coupled zero-wind frequencies are 1.146 and 2.446 Hz; the damping
    # shifts them a little, so compare against the model with the identified damping too.
    assert np.all(np.abs(np.array(c.freqs_hz) - fm) < 0.01)
    assert close(c.c_h, 20.0) and close(c.c_alpha, 0.05), (c.c_h, c.c_alpha)


def test_default_rig_coupled_frequencies_match_the_paper_modes():
    t, h, al = simulate_decay(MODEL, 0.01, 0.05, 15.0)
    r = identify(Record(t, h, al, "sim"), load_model(MODEL))
    assert abs(r.coupled.freqs_hz[0] - 1.146) < 0.01
    assert abs(r.coupled.freqs_hz[1] - 2.446) < 0.01
    assert close(r.coupled.c_h, 27.43) and close(r.coupled.c_alpha, 0.036)
