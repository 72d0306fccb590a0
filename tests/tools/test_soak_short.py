"""A 12-second version of the soak (tools/soak.py); `make soak` runs the simulated hour."""

from __future__ import annotations

import pytest
import json
import subprocess
import sys

from aeroctl.paths import REPO_ROOT


pytestmark = pytest.mark.slow


def soak(tmp_path, *args):
    return subprocess.run(
        [sys.executable, str(REPO_ROOT / "tools" / "soak.py"), "--out", str(tmp_path), *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_short_soak_keeps_telemetry_and_estimator(tmp_path):
    r = soak(tmp_path, "--duration", "12", "--decimation", "10", "--gusts", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    fig = json.loads((tmp_path / "soak.json").read_text())
    assert fig["records"] == 1200 and fig["tick_gaps"] == 0 and not fig["failures"]
    assert fig["verdict"] not in ("tripped", "diverged")
    assert 0 < fig["estimator_max_err_h_m"] <= 1e-3


def test_soak_catches_a_tight_estimator_bound(tmp_path):
    # the same run with an impossible bound must fail: the check is live
    r = soak(tmp_path, "--duration", "4", "--gusts", "1", "--h-bound-m", "1e-9")
    assert r.returncode == 1 and "estimator" in r.stdout


def test_soak_bad_argument_is_one_line(tmp_path):
    r = soak(tmp_path, "--duration", "0")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "duration" in r.stderr
