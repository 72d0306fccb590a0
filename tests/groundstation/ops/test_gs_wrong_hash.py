"""Ground-station verbs against a firmware that answers with a wrong gain-set hash.

fake_fw.py --wrong-hash reports, after a commit, another set as active (ack and status);
--arm-wrong-hash acks ARM OK but names another set in that ack. upload must fail (exit 5,
one line with both hashes' first 16 hex digits); arm must send DISARM and fail the same way.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ops_harness import REPO, aeroctl, fake_fw_and_bridge  # noqa: E402

pytestmark = pytest.mark.realtime


PAPER = REPO / "gains" / "sets" / "paper-19p06.toml"
FAST = ["--timeout", "1", "--retries", "2"]


@pytest.fixture
def fake(tmp_path, request):
    with fake_fw_and_bridge(tmp_path, request.param) as rig:
        yield rig


def _error_line(r) -> str:
    err = r.stderr.strip()
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) >= 1 and "error:" in lines[-1] and sum("error:" in ln for ln in lines) == 1, err
    return lines[-1]


def _hashes():
    from aeroctl.gainset import load_gainset
    from fake_fw import other_hash

    want = load_gainset(PAPER).set_hash()
    return want.hex()[:16], other_hash(want).hex()[:16]


@pytest.mark.parametrize("fake", [["--wrong-hash"]], indirect=True)
def test_upload_fails_when_the_firmware_names_another_set(fake):
    want, other = _hashes()
    r = aeroctl(fake["net"], "upload", "--gains", PAPER, *FAST, key_file=fake["key"], timeout_s=60)
    assert r.returncode == 5, r.stderr
    line = _error_line(r)
    assert want in line and other in line and "reports gain set" in line, line
    assert r.stdout == ""


@pytest.mark.parametrize("fake", [["--arm-wrong-hash"]], indirect=True)
def test_arm_acked_with_another_set_is_disarmed_and_fails(fake):
    net, key = fake["net"], fake["key"]
    want, other = _hashes()
    r = aeroctl(net, "upload", "--gains", PAPER, *FAST, key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr  # the commit itself reports the right set
    r = aeroctl(net, "arm", "--gains", PAPER, *FAST, key_file=key, timeout_s=60)
    assert r.returncode == 5, r.stderr
    line = _error_line(r)
    assert want in line and other in line and "sent DISARM: disarmed" in line, line
    log = fake["fw"].text()
    assert log.count("fake_fw: armed") == 1 and log.index("fake_fw: armed") < log.index("fake_fw: disarmed"), log
    r = aeroctl(net, "status", "--json", key_file=key, timeout_s=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["state"] == "disarmed"
