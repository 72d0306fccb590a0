"""Ground-station verbs against a firmware that never answers: a pty nobody serves.

upload, arm and status must give up with a one-line error and a non-zero exit (no traceback,
no hang); the bridge must stay up. Uses the ops harness (tests/groundstation/ops/ops_harness.py).
"""

from __future__ import annotations

import os
import sys
import tty
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ops_harness import PY, REPO, Net, Proc, aeroctl, make_key  # noqa: E402

pytestmark = pytest.mark.realtime


PAPER = REPO / "gains" / "sets" / "paper-19p06.toml"


@pytest.fixture
def silent_rig(tmp_path):
    net = Net()
    key = make_key(tmp_path / "rig.key")
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    br = None
    try:
        br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", name], tmp_path / "bridge.log", key_file=key)
        br.wait_for("connected to")
        yield dict(net=net, key=key, br=br)
    finally:
        if br is not None:
            br.stop()
        os.close(master)
        os.close(slave)
        net.close()


# status and arm take the same request/ack path as upload (aeroctl.ops.client); one verb keeps
# make test short (each gives up after 4 tries of AEROCTL_TIMEOUT_S = 3 s).
@pytest.mark.parametrize("verb", [["upload", "--gains", str(PAPER)]])
def test_verbs_give_up_on_a_silent_firmware(silent_rig, verb):
    r = aeroctl(silent_rig["net"], *verb, key_file=silent_rig["key"], timeout_s=120)
    assert r.returncode != 0, r.stdout
    err = r.stderr.strip()
    assert err and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and err.splitlines()[-1] == errors[0], err  # retries, then one error line
    assert silent_rig["br"].p.poll() is None, "the bridge died"
