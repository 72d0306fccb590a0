"""The ground-station loader re-derives a gain set's stability instead of trusting the file: an interval widened past what the loop holds, a sign-flipped K, edited
`checks` numbers, each with the content hash recomputed (it is no signature), and an unknown key
inside [[entry]] are refused with one line naming the entry; the committed sets load."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from aeroctl.errors import UserError
from aeroctl.gainset import content_hash, dumps_gainset, load_gainset, quantize
from aeroctl.paths import REPO_ROOT

pytestmark = pytest.mark.slow

PAPER = REPO_ROOT / "gains" / "sets" / "paper-19p06.toml"


def _rewrite(tmp_path: Path, edit, name="edited.toml") -> Path:
    doc = tomllib.loads(PAPER.read_text())
    edit(doc)
    doc["hash"]["content_sha256"] = content_hash(doc)
    out = tmp_path / name
    out.write_text(dumps_gainset(doc))
    return out


def test_committed_sets_pass_the_recomputed_checks():
    for p in sorted((REPO_ROOT / "gains" / "sets").glob("*.toml")):
        load_gainset(p)


def test_an_interval_widened_past_the_stable_range_is_refused(tmp_path):
    def widen(doc):
        doc["entry"][0]["airspeed_hi_mps"] = 40.0

    p = _rewrite(tmp_path, widen)
    load_gainset(p, verify=False)  # the file is self-consistent: only the recomputation sees it
    with pytest.raises(UserError, match=r"\[\[entry\]\] 0: the closed loop is unstable at 2\d\.\d+ m/s"):
        load_gainset(p)


def test_a_sign_flipped_feedback_gain_is_refused(tmp_path):
    def flip(doc):
        e = doc["entry"][0]
        e["K"] = [-k for k in e["K"]]
        e["quantised"]["K"] = [quantize(k, e["q"]["k"]) for k in e["K"]]

    p = _rewrite(tmp_path, flip)
    with pytest.raises(UserError, match="entry"):
        load_gainset(p)


def test_edited_checks_numbers_are_refused(tmp_path):
    def edit(doc):
        doc["entry"][0]["checks"]["loop_spectral_radius_quantised"] = 0.5

    with pytest.raises(UserError, match="checks were edited"):
        load_gainset(_rewrite(tmp_path, edit))


def test_an_unknown_key_inside_an_entry_is_refused(tmp_path):
    def extra(doc):
        doc["entry"][0]["airspeed_max_mps"] = 60.0

    with pytest.raises(UserError, match="unknown key 'airspeed_max_mps'"):
        load_gainset(_rewrite(tmp_path, extra), verify=False)


def test_the_cli_refuses_a_widened_set_with_one_line(tmp_path):
    def widen(doc):
        doc["entry"][0]["airspeed_hi_mps"] = 40.0

    p = _rewrite(tmp_path, widen)
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl", "closedloop", "--gains", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=600,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "unstable at" in r.stderr, r.stderr
