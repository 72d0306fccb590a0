"""Helpers for the identify tests (not a conftest: tests/hostsim has one, and two modules named
conftest collide when imported by name): hostsim free decays on modified rigs."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "hostsim" / "python"))
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
B_M, A_EA = 0.135, -0.8424
# "No air" and the wing c.g. on the elastic axis: plunge and pitch are independent
# single-degree-of-freedom oscillators (the Python model wants rho > 0, hence 1e-9).
DECOUPLED = dict(
    density_kg_m3=1e-9,
    cg_aft_of_leading_edge_m=B_M * (1.0 + A_EA),
    plunge_damping_kg_per_s=0.0,
    pitch_damping_kg_m2_per_s=0.0,
)


def write_model(path, **values):
    """Copy the default model file with `key = value` lines replaced; return its path."""
    text = MODEL.read_text()
    for key, value in values.items():
        pat = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M)
        assert pat.search(text), f"no key {key} in the model file"
        text = pat.sub(f"{key} = {value!r}", text, count=1)
    Path(path).write_text(text)
    return Path(path)


def simulate_decay(model_path, h0=0.0, alpha0=0.0, duration_s=20.0, **config):
    """Release the rig from (h0, alpha0) at zero wind, servo at neutral; return (t, h, alpha)
    as the encoders measure them (whole counts, unwrapped from the 16-bit counters)."""
    from hostsim import Plant

    p = Plant(model_path, **config)
    x = np.zeros(12)
    x[0], x[1] = h0, alpha0
    p.set_state(x)
    res = p.encoder_resolution()
    n = int(round(duration_s * p.config.tick_hz))
    counts = np.zeros((n, 2))
    for k in range(n):
        p.step()
        c = p.encoders()
        counts[k] = [(c[0] + 32768) % 65536 - 32768, (c[1] + 32768) % 65536 - 32768]
    t = np.arange(1, n + 1) / p.config.tick_hz
    return t, counts[:, 0] * res[0], counts[:, 1] * res[1]


@pytest.fixture
def rig_file(tmp_path):
    def make(name="rig.toml", **values):
        return write_model(tmp_path / name, **values)

    return make
