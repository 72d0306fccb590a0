"""Gain-set files: exact round trip, refusal of tampered/truncated/wrong files, float32 arrays."""

import re
import struct
import subprocess
import sys

import pytest

from aeroctl.errors import UserError
from aeroctl.gainset import (
    content_hash,
    entry_f32_arrays,
    entry_wire_bytes,
    load_gainset,
    parse_gainset,
    quantize,
    write_gainset,
)
from aeroctl.paths import REPO_ROOT

PAPER = REPO_ROOT / "gains" / "sets" / "paper-19p06.toml"
SCHED = REPO_ROOT / "gains" / "sets" / "schedule-1-37.toml"


@pytest.fixture(scope="module")
def text():
    return PAPER.read_text()


def test_committed_sets_load():
    for p in (PAPER, SCHED):
        gs = load_gainset(p)
        assert gs.n_states == 12 and gs.tick_hz == 1000.0


def test_rewrite_round_trips_floats_exactly(tmp_path):
    import tomllib

    doc = tomllib.loads(PAPER.read_text())
    out = write_gainset({k: v for k, v in doc.items() if k != "hash"}, tmp_path / "copy.toml")
    a, b = load_gainset(PAPER), load_gainset(out)
    assert a.content_sha256 == b.content_sha256
    assert a.entries[0].Phi == b.entries[0].Phi and a.entries[0].L == b.entries[0].L


def test_write_refuses_to_overwrite(tmp_path):
    import tomllib

    doc = tomllib.loads(PAPER.read_text())
    p = tmp_path / "x.toml"
    write_gainset(doc, p)
    with pytest.raises(UserError, match="never edited in place"):
        write_gainset(doc, p)
    write_gainset(doc, p, force=True)


def _first_float_line(text, key):
    m = re.search(rf"^{key} = \[(-?[0-9][^,\]]*)", text, re.M)
    return m


def test_one_changed_digit_is_refused(tmp_path, text):
    i = text.index("K = [") + len("K = [")
    j = next(k for k in range(i, len(text)) if text[k].isdigit() and text[k] not in "09")
    bad = text[:j] + str(int(text[j]) + 1) + text[j + 1 :]
    with pytest.raises(UserError, match="content hash mismatch"):
        parse_gainset(bad, "bad.toml")


def test_truncated_file_is_refused(text):
    for n in (len(text) // 3, len(text) - 40):
        with pytest.raises(UserError, match="gain set bad.toml:"):
            parse_gainset(text[:n], "bad.toml")


def _rehashed(text, old, new):
    """Edit the text and fix the content hash, so the check under test is not the hash."""
    import tomllib

    assert old in text
    t = text.replace(old, new, 1)
    doc = tomllib.loads(t)
    return t.replace(doc["hash"]["content_sha256"], content_hash(doc))


def test_nan_is_refused_even_with_a_valid_hash(text):
    m = re.search(r"^K = \[([^,]+),", text, re.M)
    bad = text.replace(m.group(0), "K = [nan,", 1)
    with pytest.raises(UserError, match=r"entry\[0\]\.K\[0\] must be finite"):
        parse_gainset(bad, "bad.toml")


def test_wrong_dimension_is_refused(text):
    m = re.search(r"^K = \[([^,]+), ", text, re.M)
    bad = _rehashed(text, m.group(0), "K = [")
    with pytest.raises(UserError, match=r"K must have 12 entries, got 11"):
        parse_gainset(bad, "bad.toml")


def test_missing_key_is_refused(text):
    bad = _rehashed(text, "\ntick_hz = 1000.0\n", "\n")
    with pytest.raises(UserError, match=r"missing key \[meta\]\.tick_hz"):
        parse_gainset(bad, "bad.toml")


def test_quantised_copy_inconsistent_with_floats_is_refused(text):
    m = re.search(r"^K = \[(-?[0-9.e+-]+),", text, re.M)
    v = float(m.group(1))
    bad = _rehashed(text, m.group(0), f"K = [{v * 1.01!r},")
    with pytest.raises(UserError, match=r"quantised\.K is not round"):
        parse_gainset(bad, "bad.toml")


def test_wrong_convention_is_refused(text):
    bad = _rehashed(text, "predictor: L = Phi P C' (C P C' + R)^-1", "filter: L = P C' (C P C' + R)^-1")
    with pytest.raises(UserError, match="conventions must be exactly"):
        parse_gainset(bad, "bad.toml")


def test_quantize_rounds_half_away_and_saturates():
    assert quantize(0.5, 0) == 1 and quantize(-0.5, 0) == -1 and quantize(0.49, 0) == 0
    assert quantize(1.0, 31) == 2**31 - 1 and quantize(-3.0, 31) == -(2**31)


def test_f32_arrays_are_padded_row_major_float32():
    gs = load_gainset(PAPER)
    e = gs.entries[0]
    a = entry_f32_arrays(e)
    assert [len(a[k]) for k in ("Phi", "Gamma", "L", "C", "K")] == [256, 16, 32, 32, 16]
    assert a["Phi"][1 * 16 + 4] == struct.unpack("<f", struct.pack("<f", e.Phi[1][4]))[0]
    assert a["L"][3 * 2 + 1] == pytest.approx(e.L[3][1], rel=1e-7)
    assert a["C"][0] == 1.0 and a["C"][16 + 1] == 1.0
    assert all(v == 0.0 for v in a["Phi"][12:16]) and all(v == 0.0 for v in a["K"][12:])
    assert len(entry_wire_bytes(e)) == 2 + 16 + 2 * 4 * 352 + 8


def test_loader_and_codegen_do_not_import_numpy():
    code = (
        "import sys, aeroctl.codegen, aeroctl.gainset; "
        f"aeroctl.codegen.render_header({str(SCHED)!r}); "
        "bad = [m for m in ('numpy', 'control', 'scipy') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
