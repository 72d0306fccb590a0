"""The design model against the spec's numbers and the reference matrices."""

import json
import math

import numpy as np
import pytest

from aeroctl.errors import UserError
from aeroctl.flutter import sweep
from aeroctl.model import (
    STATE_NAMES_12,
    lag_poles,
    load_model,
    parse_model,
    state_space,
    t_functions,
    zero_wind_frequencies_hz,
)
from aeroctl.paths import DEFAULT_MODEL, REPO_ROOT

REFERENCE = REPO_ROOT / "tests" / "data" / "ss_nata1997_u19p06.json"
MODEL_TEXT = DEFAULT_MODEL.read_text()

# plant-model.md §3, c = 0.6, a = -0.8424.
T_TABLE = {
    "T1": -0.072956,
    "T3": -0.021994,
    "T4": -0.447295,
    "T5": -0.609673,
    "T7": 0.013462,
    "T8": 0.097710,
    "T9": 0.273734,
    "T10": 1.727295,
    "T11": 0.934541,
    "T12": 0.039951,
}


@pytest.fixture(scope="module")
def rig():
    return load_model(DEFAULT_MODEL)


@pytest.fixture(scope="module")
def reference():
    return json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("name", sorted(T_TABLE))
def test_t_function_matches_table_to_6_digits(name):
    assert t_functions(0.6, -0.8424)[name] == pytest.approx(T_TABLE[name], abs=5e-7)


def test_t_function_sign_checks():
    T = t_functions(0.6, -0.8424)
    assert 2 * T["T10"] == pytest.approx(3.455, abs=5e-4)
    assert -(T["T4"] + T["T10"]) / 2 == pytest.approx(-0.640, abs=5e-4)


def test_derived_unbalance(rig):
    assert rig.x_alpha == pytest.approx(0.4891, abs=5e-5)
    assert rig.S_alpha == pytest.approx(0.13530, abs=5e-5)


def test_state_order_is_the_reference_contract(reference):
    assert list(STATE_NAMES_12) == reference["states"]


@pytest.mark.parametrize("mat", ["A", "B", "C", "D"])
def test_matrices_match_reference_at_19p06(rig, reference, mat):
    got = dict(zip("ABCD", state_space(rig, reference["airspeed_mps"])))[mat]
    ref = np.array(reference[mat], dtype=float)
    assert got.shape == ref.shape
    scale = np.maximum(np.abs(ref), 1e-12)
    mask = ref != 0
    assert np.all(np.abs(got - ref)[mask] / scale[mask] < 1e-6)
    assert np.all(np.abs(got[~mask]) < 1e-12)


@pytest.mark.parametrize("U", [0.5, 8.0, 15.33, 19.06, 31.4])
def test_8_and_12_state_models_share_aeroelastic_eigenvalues(rig, U):
    l12 = np.linalg.eigvals(state_space(rig, U, 12)[0])
    l8 = np.linalg.eigvals(state_space(rig, U, 8)[0])
    # Every 8-state eigenvalue is a 12-state one ...
    for lam in l8:
        assert np.min(np.abs(l12 - lam)) < 1e-6 * max(1.0, abs(lam))
    # ... and the four extra 12-state eigenvalues are the repeated lag poles.
    rest = list(l12)
    for lam in l8:
        rest.pop(int(np.argmin(np.abs(np.array(rest) - lam))))
    p1, p2 = lag_poles(rig, U)
    assert sorted(np.real(rest)) == pytest.approx(sorted([-p1, -p1, -p2, -p2]), rel=1e-6)


def test_zero_wind_frequencies(rig):
    f = zero_wind_frequencies_hz(rig)
    assert f == sorted(f)
    assert f[0] == pytest.approx(1.146, abs=0.005)
    assert f[1] == pytest.approx(2.446, abs=0.005)


@pytest.mark.parametrize("n_states", [12, 8])
def test_flutter_point(rig, n_states):
    res = sweep(rig, 0.5, 40.0, 0.5, n_states)
    assert res.flutter_speed_mps == pytest.approx(15.33, abs=0.05)
    assert res.flutter_freq_hz == pytest.approx(2.066, abs=0.01)
    assert res.unstable_branch == "pitch"
    assert res.branch_freq0_hz["pitch"] == pytest.approx(1.15, abs=0.01)


def test_flutter_speed_does_not_depend_on_grid(rig):
    a = sweep(rig, 0.5, 40.0, 0.05).flutter_speed_mps
    b = sweep(rig, 1.0, 39.0, 1.7).flutter_speed_mps
    assert a == pytest.approx(b, abs=1e-6)


def test_stable_below_and_unstable_above_flutter(rig):
    Uf = sweep(rig, 0.5, 40.0, 0.5).flutter_speed_mps
    assert np.max(np.linalg.eigvals(state_space(rig, Uf - 0.05)[0]).real) < 0
    assert np.max(np.linalg.eigvals(state_space(rig, Uf + 0.05)[0]).real) > 0


def _edit(old, new):
    assert old in MODEL_TEXT
    return MODEL_TEXT.replace(old, new, 1)


BAD_MODELS = [
    ("missing key", _edit("pitch_inertia_kg_m2 = 0.065", ""), "missing key [structure] pitch_inertia_kg_m2"),
    ("missing section", _edit("[air]\ndensity_kg_m3 = 1.225", ""), "missing section [air]"),
    ("wrong type", _edit("plunge_mass_kg = 12.387", 'plunge_mass_kg = "heavy"'), "plunge_mass_kg must be a number"),
    ("negative mass", _edit("plunge_mass_kg = 12.387", "plunge_mass_kg = -12.387"), "plunge_mass_kg must be > 0"),
    (
        "elastic axis off chord",
        _edit("elastic_axis_a = -0.8424", "elastic_axis_a = -1.2"),
        "elastic_axis_a must satisfy |a| < 1",
    ),
    (
        "hinge forward of axis",
        _edit("flap_hinge_c = 0.6", "flap_hinge_c = -0.9"),
        "flap_hinge_c must be aft of the elastic axis",
    ),
    ("not finite", _edit("density_kg_m3 = 1.225", "density_kg_m3 = nan"), "density_kg_m3 must be finite"),
    ("unknown key", _edit("span_m = 0.6", "span_m = 0.6\nspam_m = 1.0"), "unknown key [geometry] spam_m"),
    (
        "integer counts",
        _edit("pitch_counts_per_rev = 10000", "pitch_counts_per_rev = 10000.5"),
        "pitch_counts_per_rev must be an integer",
    ),
    (
        "inertia too small",
        _edit("pitch_inertia_kg_m2 = 0.065", "pitch_inertia_kg_m2 = 0.001"),
        "pitch_inertia_kg_m2 = 0.001 is below",
    ),
    (
        "negative damping",
        _edit("plunge_damping_kg_per_s = 27.43", "plunge_damping_kg_per_s = -1.0"),
        "plunge_damping_kg_per_s must be >= 0",
    ),
    ("not toml", MODEL_TEXT + "\n[[[", "not valid TOML"),
]


@pytest.mark.parametrize("label,text,message", BAD_MODELS, ids=[b[0] for b in BAD_MODELS])
def test_bad_model_file_is_refused_naming_the_key(label, text, message):
    with pytest.raises(UserError) as exc:
        parse_model(text, "bad.toml")
    assert message in str(exc.value)
    assert "bad.toml" in str(exc.value)


def test_default_model_parses_with_content_hash(rig):
    assert rig.name == "nata-1997"
    assert len(rig.content_sha256) == 64
    assert rig.pitch_rad_per_count == pytest.approx(6.2832e-4, rel=1e-4)


def test_negative_airspeed_refused(rig):
    with pytest.raises(UserError, match="airspeed"):
        state_space(rig, -1.0)


def test_coulomb_model_is_energy_equivalent_to_the_viscous_damping_at_the_release_amplitude():
    """gains/models/nata-1997-coulomb.toml: F_c = pi c w X / 4 per axis (X = 0.01 m, 0.0875 rad,
    w the zero-wind coupled frequency), viscous damping removed, everything else nata-1997's."""
    from aeroctl.model import zero_wind_frequencies_hz

    vis = load_model(DEFAULT_MODEL)
    cou = load_model(REPO_ROOT / "gains" / "models" / "nata-1997-coulomb.toml")
    f_h, f_a = zero_wind_frequencies_hz(vis)
    assert cou.plunge_coulomb_n == pytest.approx(math.pi * vis.c_h * 2 * math.pi * f_h * 0.01 / 4, rel=1e-3)
    assert cou.pitch_coulomb_nm == pytest.approx(math.pi * vis.c_alpha * 2 * math.pi * f_a * 0.0875 / 4, rel=1e-3)
    assert cou.c_h == 0.0 and cou.c_alpha == 0.0
    assert (cou.k_h, cou.k_alpha, cou.I_alpha, cou.jones_A) == (vis.k_h, vis.k_alpha, vis.I_alpha, vis.jones_A)
    # without viscous damping the friction-free flutter speed drops from 15.33 to 14.57 m/s
    assert sweep(cou, 10.0, 20.0, 0.1).flutter_speed_mps == pytest.approx(14.565, abs=0.01)
