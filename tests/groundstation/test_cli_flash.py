"""`aeroctl flash` (spec: the ground station's flash verb) over tools/flash.sh:
without a tool it fails with one line (exit 1); with a probe (a stand-in `pyocd` on PATH that
records its arguments) it writes the ELF, then the key record at sector 11."""

from __future__ import annotations

import pytest
import os
import subprocess
import sys

from aeroctl.link import generate_key_file
from aeroctl.paths import REPO_ROOT
from aeroctl.target import key_record
from aeroctl.link import load_key

pytestmark = pytest.mark.slow


FAKE_PYOCD = """#!/bin/sh
echo "$@" >> "$FAKE_PYOCD_LOG"
if [ "$1" = list ]; then echo "  0  STLINK-V3 (fake)  0001"; fi
if [ "$1" = flash ]; then for a in "$@"; do last=$a; done; cp "$last" "$FAKE_PYOCD_LOG.$(basename "$last")"; fi
exit 0
"""


def _run(tmp_path, *args, fake: bool):
    bindir = tmp_path / "bin"
    bindir.mkdir(exist_ok=True)
    if fake:
        (bindir / "pyocd").write_text(FAKE_PYOCD)
        (bindir / "pyocd").chmod(0o755)
    env = dict(os.environ, PATH=f"{bindir}:/usr/bin:/bin", FAKE_PYOCD_LOG=str(tmp_path / "pyocd.log"))
    return subprocess.run(
        [sys.executable, "-m", "aeroctl", "flash", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO_ROOT,
        timeout=600,
    )


def _elf(tmp_path):
    elf = tmp_path / "fw.elf"
    elf.write_bytes(b"\x7fELF-not-really")
    return elf


def test_flash_without_a_tool_is_one_line(tmp_path):
    r = _run(tmp_path, "--elf", _elf(tmp_path), fake=False)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "no flashing tool" in r.stderr, r.stderr


def test_flash_refuses_a_key_record_for_an_image_without_one(tmp_path):
    key = tmp_path / "rig.key"
    generate_key_file(key)
    r = _run(tmp_path, "--elf", _elf(tmp_path), "--key-file", key, fake=True)
    assert r.returncode == 2 and "no _key_record symbol" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not (tmp_path / "pyocd.log").exists() or "flash" not in (tmp_path / "pyocd.log").read_text()


def test_flash_writes_the_elf_then_the_key_record(tmp_path):
    key = tmp_path / "rig.key"
    generate_key_file(key)
    # a real image: the key record's address is its _key_record symbol (make test builds it)
    elf = tmp_path / "fw.elf"
    elf.write_bytes((REPO_ROOT / "build" / "stm32f4" / "firmware.elf").read_bytes())
    r = _run(tmp_path, "--elf", elf, "--key-file", key, fake=True)
    assert r.returncode == 0, r.stderr
    calls = [ln.split() for ln in (tmp_path / "pyocd.log").read_text().splitlines() if ln.startswith("flash")]
    assert len(calls) == 2, calls
    assert calls[0][-1].endswith("fw.elf") and "--base-address" not in calls[0]
    assert calls[1][calls[1].index("--base-address") + 1] == "0x080E0000"
    assert (tmp_path / "pyocd.log.key_record.bin").read_bytes() == key_record(load_key(key))


def test_flash_checks_the_key_before_touching_the_board(tmp_path):
    (tmp_path / "bad.key").write_text("zz\n")
    r = _run(tmp_path, "--elf", _elf(tmp_path), "--key-file", tmp_path / "bad.key", fake=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "pyocd.log").exists()
