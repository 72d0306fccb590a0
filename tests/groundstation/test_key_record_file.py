"""make flash-key's image: the rig key as the board's key record (the bytes the QEMU runs load
with -device loader, from the same function), and its bad-input paths (one line, non-zero)."""

from __future__ import annotations

import pytest
import struct
import subprocess
import sys

from aeroctl.link import crc32c, generate_key_file, load_key
from aeroctl.paths import REPO_ROOT
from aeroctl.target import KEY_RECORD_MAGIC


pytestmark = pytest.mark.slow


def test_key_record_image_layout(tmp_path):
    key_file = tmp_path / "rig.key"
    generate_key_file(key_file)
    out = tmp_path / "rec" / "key_record.bin"
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl.keyrecord", str(key_file), str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    rec = out.read_bytes()
    magic, n = struct.unpack("<II", rec[:8])
    assert (magic, n, len(rec)) == (KEY_RECORD_MAGIC, 32, 44)
    assert rec[8:40] == load_key(key_file)
    assert struct.unpack("<I", rec[40:])[0] == crc32c(rec[:40])


def test_key_record_bad_key_is_one_line(tmp_path, capsys):
    from aeroctl import keyrecord

    (tmp_path / "bad.key").write_text("not hex\n")
    rc = keyrecord.main([str(tmp_path / "bad.key"), str(tmp_path / "o.bin")])  # in process
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "keyrecord: error:" in err, err
    assert not (tmp_path / "o.bin").exists()


def test_make_flash_key_needs_a_key(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    r = subprocess.run(["make", "-s", "-C", str(REPO_ROOT), "flash-key"], capture_output=True, text=True, env=env)
    assert r.returncode != 0 and "KEY_FILE=" in r.stderr, r.stderr
