"""`aeroctl campaign --target rig` end to end: through the bridge to the firmware host build
(the tunnel at 10 m/s), one step: airspeed, log, arm the zero-feedback set, PRBS, disarm; the
recorded run is identified from the telemetry (excitation = flap command + K x^, K = 0 here)."""

from __future__ import annotations

import json
import math
import subprocess

import pytest
from ops_harness import HOST_RIG_ARGS, PY, REPO, Net, aeroctl, make_key, start_bridge, start_real_fw

pytestmark = pytest.mark.realtime


SET = REPO / "gains" / "sets" / "openloop-1-13.toml"


def test_one_campaign_step_on_the_host_rig_through_the_bridge(tmp_path):
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs = []
    try:
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", (*HOST_RIG_ARGS, "--speed", "10"))
        procs.append(fw)
        procs.append(start_bridge(net, pty, key, tmp_path / "bridge.log"))
        r = aeroctl(net, "upload", "--gains", SET, key_file=key)
        assert r.returncode == 0, r.stderr
        out = tmp_path / "camp"
        r = subprocess.run(
            [
                PY,
                "-m",
                "aeroctl",
                "campaign",
                "--target",
                "rig",
                "--yes",
                "--speeds",
                "10",
                "--duration",
                "12",
                "--out",
                str(out),
                "--json",
            ],
            capture_output=True,
            text=True,
            env=net.env(key),
            preexec_fn=net.preexec(),
            cwd=REPO,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()
    d = json.loads(r.stdout)
    (step,) = d["steps"]
    run = out / "U010.00"
    assert step["run"] == str(run) and step["tripped"] is None
    assert (run / "lcm.log").exists() and (run / "summary.json").exists()
    note = json.loads((run / "campaign_run.json").read_text())
    assert note["airspeed_mps"] == 10 and note["excitation"]["kind"] == "prbs"
    # the two aeroelastic modes of the model at 10 m/s (1.53 Hz, 2.39 Hz), from the rig's telemetry
    assert "modes" in step, step
    freqs = sorted(m["freq_hz"] for m in step["modes"])
    assert (
        len(freqs) == 2 and math.isclose(freqs[0], 1.531, rel_tol=0.03) and math.isclose(freqs[1], 2.392, rel_tol=0.03)
    ), freqs
    assert "all speeds flown" in d["stopped"]
