"""Codegen: byte-stable, stdlib-only, compiles under the core's flags, refuses bad input."""

import re
import shutil
import subprocess
import sys

import pytest

from aeroctl.codegen import render_header
from aeroctl.gainset import load_gainset
from aeroctl.paths import REPO_ROOT

pytestmark = pytest.mark.slow


SCHED = REPO_ROOT / "gains" / "sets" / "schedule-1-37.toml"
PAPER = REPO_ROOT / "gains" / "sets" / "paper-19p06.toml"
GAINS_H = REPO_ROOT / "firmware" / "core" / "gains.h"


def codegen(*args):
    return subprocess.run(
        [sys.executable, "-m", "aeroctl.codegen", *map(str, args)], capture_output=True, text=True, timeout=120
    )


def test_codegen_is_byte_stable(tmp_path):
    a, b = tmp_path / "a.h", tmp_path / "b.h"
    assert codegen(SCHED, a).returncode == 0
    assert codegen(SCHED, b).returncode == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_text() == render_header(SCHED)


def test_banner_names_source_and_hash_and_has_no_timestamp():
    text = render_header(SCHED)
    gs = load_gainset(SCHED)
    head = text.split("#ifndef")[0]
    assert "gains/sets/schedule-1-37.toml" in head
    assert gs.content_sha256 in head and gs.file_sha256 in head
    assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", text)


def test_floats_round_trip_as_float32():
    import struct

    text = render_header(PAPER)
    e = load_gainset(PAPER).entries[0]
    k0 = struct.unpack("<f", struct.pack("<f", e.K[0]))[0]
    m = re.search(r"\.K = \{\s*([^,]+)f,", text)
    assert struct.unpack("<f", struct.pack("<f", float(m.group(1))))[0] == k0


@pytest.mark.skipif(not GAINS_H.exists() or shutil.which("gcc") is None, reason="no gains.h/gcc")
def test_header_compiles_against_gains_h(tmp_path):
    (tmp_path / "gains_default.h").write_text(render_header(SCHED))
    src = tmp_path / "t.c"
    src.write_text('#include "gains_default.h"\nint main(void) { return gains_default.n_entries == 7 ? 0 : 1; }\n')
    r = subprocess.run(
        [
            "gcc",
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-ffp-contract=off",
            f"-I{GAINS_H.parent}",
            f"-I{tmp_path}",
            str(src),
            "-o",
            str(tmp_path / "t"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert subprocess.run([str(tmp_path / "t")]).returncode == 0


def test_codegen_refuses_a_bad_file_with_one_line(tmp_path, capsys):
    from aeroctl import codegen as cg

    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("design_airspeed_mps = 19.06", "design_airspeed_mps = 19.07"))
    out = tmp_path / "o.h"
    rc = cg.main([str(bad), str(out)])  # in process: the module's own entry point
    err = capsys.readouterr().err
    assert rc == 2 and "content hash mismatch" in err and err.count("\n") == 1
    assert "Traceback" not in err and not out.exists()
    assert cg.main([]) == 2
