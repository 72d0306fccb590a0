"""Short run of the link bad-input harness (tests/firmware/core/fuzz_link.c); `make fuzz` runs the long one."""

from __future__ import annotations

import json
import subprocess

import pytest

from aeroctl.paths import BUILD_DIR

FUZZ = BUILD_DIR / "reliability" / "fuzz_link"


def run(*args: str) -> subprocess.CompletedProcess:
    if not FUZZ.exists():
        pytest.fail(f"{FUZZ} missing: build it with make (mk/reliability.mk)")
    return subprocess.run([str(FUZZ), *args], capture_output=True, text=True, timeout=600)


def test_short_campaign_has_no_violation(tmp_path):
    out = tmp_path / "fuzz.json"
    r = run("3000", "11", str(out))
    assert r.returncode == 0, r.stderr + r.stdout
    fig = json.loads(out.read_text())
    assert fig["inputs"] >= 3000
    assert fig["violations"] == 0 and fig["state_faults"] == 0 and fig["count_faults"] == 0
    # the campaign really sent bad frames and signed bad requests, and they were all refused
    assert fig["rx_errors"] > 1000 and fig["nacks"] > 100
    # and retried some (fresh counter, same seq) and got the same NACK back, once each
    assert fig["retries"] > 20


def test_bad_arguments_are_one_line_errors():
    r = run("lots")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "INPUTS" in r.stderr


def test_unsigned_hil_frame_does_not_block_the_link():
    r = run("--hil-probe")
    assert r.returncode == 0, r.stdout
