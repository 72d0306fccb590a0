"""Fixtures for the hostsim tests: the ctypes wrapper, the rig model file and modified copies."""

import pytest

from hostsim_util import MODEL, REFERENCE, REPO, write_model  # noqa: F401 (fixtures use them)


@pytest.fixture
def model_path():
    return MODEL


@pytest.fixture
def decoupled_model(tmp_path):
    """A rig with no air and the wing c.g. on the elastic axis: plunge and pitch are two
    independent single-degree-of-freedom oscillators. Viscous damping zero unless overridden."""

    def make(**values):
        b, a = 0.135, -0.8424
        base = dict(
            density_kg_m3=0.0,
            cg_aft_of_leading_edge_m=b * (1.0 + a),
            plunge_damping_kg_per_s=0.0,
            pitch_damping_kg_m2_per_s=0.0,
        )
        base.update(values)
        return write_model(tmp_path, "decoupled.toml", **base)

    return make
