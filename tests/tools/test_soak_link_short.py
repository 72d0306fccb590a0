"""A 15-second version of the soak through the link (tools/soak.py --via link): aeroctl-fw in
real time on a pty, the bridge, the logger, upload/airspeed/telemetry/arm as subprocesses; then
judged from the LCM log and rrd against the firmware's truth file. `make soak` runs the hour.

The firmware runs with --flow-control: on a loaded machine the bridge falls behind 200 frames/s
and the firmware's outbox would overflow (frames flagged tx_dropped); waiting for it, the run
judges what the ground station's chain (bridge, LCM, logger) does with every frame."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from aeroctl.paths import REPO_ROOT

pytestmark = pytest.mark.realtime


def test_short_link_soak_loses_nothing_and_tracks(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "tools" / "soak.py"),
            "--via",
            "link",
            "--out",
            str(tmp_path),
            "--duration",
            "15",
            "--gusts",
            "2",
            "--release-at",
            "8",
            "--decimation",
            "5",
            "--flow-control",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    fig = json.loads((tmp_path / "soak.json").read_text())
    assert not fig["failures"] and fig["final_state"] == "armed"
    assert fig["telemetry"]["decimation_ticks"] == 5  # the telemetry verb took effect
    assert fig["telemetry"]["gaps"] == 0 and fig["frames_missing"] == 0
    # every frame the firmware produced while the logger ran is in the LCM log and the rrd
    assert fig["records"] == fig["truth_frames_in_span"] == fig["rrd_frames"] >= 15 * 1000 / 5
    # --duration counts from the release (--release-at 8): the run went on that long on the
    # firmware's clock. (Not from armed_at_fw_s: that is read by a status request after the arm
    # verb returned, which on a loaded machine is a second or more after the release.)
    assert fig["final_fw_s"] >= 8 + 15 and fig["armed_at_fw_s"] < 8 + 15
    assert 0 < fig["estimator_max_err_h_m"] <= 1e-3 and fig["estimator_frames"] > 2000
    assert all(v == 0 for v in fig["firmware_counters_last"].values()), fig["firmware_counters_last"]
    # the truth file carries the plant's motion (the 5 mm release: the hand pre-roll reached it)
    assert fig["max_abs_h_m"] > 0.004
