"""`aeroctl sim --target qemu --compare` runs the open-loop twin on the same target as the
controlled run (it used to run the twin on the host runner)."""

from __future__ import annotations

import pytest

from aeroctl import target
from aeroctl.simrun import Scenario, run_scenario
from aeroctl.verbs.sim import simulate


pytestmark = pytest.mark.slow


def test_compare_twin_runs_on_the_same_target(tmp_path, monkeypatch):
    calls = []

    def fake_qemu(sc, out, forged=None):  # the host runner stands in for QEMU here
        calls.append(sc.open_loop)
        return run_scenario(sc, out)

    monkeypatch.setattr(target, "run_qemu_scenario", fake_qemu)
    sc = Scenario(name="cmp", speed_mps=16.0, ic_h_m=0.005, duration_s=1.0)
    res = simulate(sc, tmp_path, compare=True, rrd=False, target="qemu")
    assert calls == [False, True]
    assert "open_loop" in res
