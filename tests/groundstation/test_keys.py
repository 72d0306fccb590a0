"""Keys on disk: a key file others can read is refused with one line by the
tools and the host firmware; a binary or oversized key file is one line too; the key record
`aeroctl flash` makes (the raw key) is owner-only while it exists and is gone afterwards,
whether flashing worked or failed; `aeroctl keygen` writes 0600."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

from aeroctl.link import generate_key_file
from aeroctl.paths import REPO_ROOT

from test_cli_flash import _run

FW = REPO_ROOT / "build" / "host" / "aeroctl-fw"


def _one_line_refusal(r, code=2):
    assert r.returncode == code, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


def test_a_key_file_others_can_read_is_refused_by_the_tools_and_the_host_firmware(tmp_path):
    key = tmp_path / "rig.key"
    generate_key_file(key)
    key.chmod(0o644)
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl.keyrecord", str(key), str(tmp_path / "rec.bin")],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
    )
    _one_line_refusal(r)
    assert "mode 0644" in r.stderr and "chmod 600" in r.stderr, r.stderr
    assert not (tmp_path / "rec.bin").exists()
    rig = [
        "--model",
        str(REPO_ROOT / "gains" / "models" / "nata-1997.toml"),
        "--rig",
        str(REPO_ROOT / "build" / "gen" / "rig_config.txt"),
    ]
    r = subprocess.run([str(FW), *rig, "--key-file", str(key), "--duration", "0.01"], capture_output=True, text=True)
    assert r.returncode != 0 and "chmod 600" in r.stderr and "Traceback" not in r.stderr, r.stderr
    key.chmod(0o600)
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl.keyrecord", str(key), str(tmp_path / "rec.bin")],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
    )
    assert r.returncode == 0, r.stderr


def test_binary_and_device_key_files_are_one_line(tmp_path):
    binkey = tmp_path / "bin.key"
    binkey.write_bytes(bytes(range(256)))
    binkey.chmod(0o600)
    for path in (binkey, "/dev/zero", tmp_path):
        r = subprocess.run(
            [sys.executable, "-m", "aeroctl.keyrecord", str(path), str(tmp_path / "rec.bin")],
            capture_output=True,
            text=True,
            cwd=REPO_ROOT,
            timeout=60,
        )
        _one_line_refusal(r)


def test_flash_leaves_no_key_record_behind_after_success_or_failure(tmp_path, monkeypatch):
    key = tmp_path / "rig.key"
    generate_key_file(key)
    old = REPO_ROOT / "build" / "stm32f4" / "key_record.bin"
    before = old.exists() and old.stat().st_mtime
    tmproot = tmp_path / "tmp"
    tmproot.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmproot))
    # success (a stand-in probe tool records what it was given; a real image: the key record's
    # address is its _key_record symbol, make test builds it)
    real = tmp_path / "real.elf"
    real.write_bytes((REPO_ROOT / "build" / "stm32f4" / "firmware.elf").read_bytes())
    r = _run(tmp_path, "--elf", real, "--key-file", key, fake=True)
    assert r.returncode == 0, r.stderr
    # failures: no flashing tool on PATH (exit 1), a missing ELF after the record was made (exit 2)
    (tmp_path / "f").mkdir()
    r = _run(tmp_path / "f", "--elf", real, "--key-file", key, fake=False)
    assert r.returncode == 1, r.stderr
    r = _run(tmp_path, "--elf", tmp_path / "missing.elf", "--key-file", key, fake=True)
    assert r.returncode == 2, r.stderr
    assert list(tmproot.iterdir()) == [], list(tmproot.iterdir())
    assert (old.exists() and old.stat().st_mtime) == before  # nothing written into build/


def test_the_key_record_is_owner_only_while_it_exists(tmp_path):
    from aeroctl.target import write_key_record_file

    key = tmp_path / "rig.key"
    generate_key_file(key)
    os.umask(0o022)
    out = write_key_record_file(key, tmp_path / "rec" / "key_record.bin")
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert [p.name for p in out.parent.iterdir()] == ["key_record.bin"]


def test_keygen_writes_an_owner_only_file(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl", "keygen", "--out", str(tmp_path / "k")],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
    )
    assert r.returncode == 0, r.stderr
    assert stat.S_IMODE((tmp_path / "k").stat().st_mode) == 0o600
