"""Fixtures for the hostsim tests: the ctypes wrapper, the rig model file and modified copies."""

import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "hostsim" / "python"))
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
REFERENCE = REPO / "tests" / "data" / "ss_nata1997_u19p06.json"


def write_model(tmp_path, name="rig.toml", drop=(), **values):
    """Copy the default model file with `key = value` lines replaced (values as TOML text or
    numbers) and the keys in `drop` removed; return its path."""
    text = MODEL.read_text()
    for key, value in values.items():
        pat = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M)
        assert pat.search(text), f"no key {key} in the model file"
        text = pat.sub(f"{key} = {value!r}" if not isinstance(value, str) else f"{key} = {value}",
                       text, count=1)
    for key in drop:
        pat = re.compile(rf"^{re.escape(key)}\s*=.*\n", re.M)
        assert pat.search(text), f"no key {key} in the model file"
        text = pat.sub("", text, count=1)
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def model_path():
    return MODEL


@pytest.fixture
def decoupled_model(tmp_path):
    """A rig with no air and the wing c.g. on the elastic axis: plunge and pitch are two
    independent single-degree-of-freedom oscillators. Viscous damping zero unless overridden."""

    def make(**values):
        b, a = 0.135, -0.8424
        base = dict(density_kg_m3=0.0, cg_aft_of_leading_edge_m=b * (1.0 + a),
                    plunge_damping_kg_per_s=0.0, pitch_damping_kg_m2_per_s=0.0)
        base.update(values)
        return write_model(tmp_path, "decoupled.toml", **base)

    return make
