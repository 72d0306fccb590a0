"""`aeroctl sim --scenario FILE` uses the scenario file's `model` unless --model is given (the
option's default used to override every scenario's model)."""

from __future__ import annotations

import pytest
import subprocess
import sys

from aeroctl.paths import REPO_ROOT


pytestmark = pytest.mark.slow


def _sim(tmp_path, *args):
    return subprocess.run(
        [sys.executable, "-m", "aeroctl", "sim", *args, "--no-rrd", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=300,
    )


def test_scenario_model_is_used_and_flag_overrides_it(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(f'model = "{tmp_path / "missing-model.toml"}"\nspeed_mps = 10.0\nic_h_m = 0.005\nduration_s = 0.5\n')
    r = _sim(tmp_path, "--scenario", sc)
    assert r.returncode == 2 and "missing-model.toml" in r.stderr, r.stderr
    r = _sim(tmp_path, "--scenario", sc, "--model", REPO_ROOT / "gains" / "models" / "nata-1997.toml")
    assert r.returncode == 0, r.stderr
