"""Gain persistence end to end on the host board: power loss during a save, corrupted storage.

The lockstep runner (build/host/aeroctl-sim) saves with --save-at (SAVE_GAINS while disarmed),
cuts power with --power-loss-after BYTES (board_host_power_loss_after: exit 75 mid-write) and
reports with --boot-from-flash which set app_init loaded from the flash file (crc32 over the
whole active gains_set_t, so "old", "new" and a mixture are told apart).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from aeroctl.gainset import load_gainset
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.rigcodegen import write_rig_files
from aeroctl.runfile import read_run
from aeroctl.simrun import RUNNERS, write_runner_gains

OLD = GAIN_SETS_DIR / "paper-19p06.toml"
NEW = GAIN_SETS_DIR / "schedule-1-37.toml"
BOOT_RE = re.compile(r"^boot: rc=(-?\d+) (\S+) set=(\S+) entries=(\d+) hash=([0-9a-f]{64}) crc32=([0-9a-f]{8})$", re.M)
STATUS_NO_GAINS = 1
HOST_SLOT_BYTES = 32768  # board_host.h BOARD_HOST_GAIN_SLOT_BYTES: slot B starts here in the flash file


class Rig:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        _, self.rig = write_rig_files(str(DEFAULT_MODEL), tmp)
        self.bins = {}
        for p in (OLD, NEW):
            self.bins[p] = write_runner_gains(load_gainset(p), tmp / f"{p.stem}.bin")
        self.n = 0

    def sim(self, *extra: str) -> subprocess.CompletedProcess:
        self.n += 1
        exe = RUNNERS["float"]
        assert exe.exists(), f"{exe} missing (make sim-runner)"
        a = [
            str(exe),
            "--model",
            str(DEFAULT_MODEL),
            "--rig",
            str(self.rig),
            "--out",
            str(self.tmp / f"o{self.n}"),
            "--speed",
            "0",
            "--duration",
            "0.05",
            "--preroll",
            "0.2",
            *extra,
        ]
        return subprocess.run(a, capture_output=True, text=True, timeout=120)

    def save(self, flash: Path, gains: Path, cut: int | None = None) -> subprocess.CompletedProcess:
        extra = ["--power-loss-after", str(cut)] if cut is not None else []
        return self.sim(
            "--gains", str(self.bins[gains]), "--open-loop", "--flash", str(flash), "--save-at", "0.01", *extra
        )

    def boot(self, flash: Path) -> dict:
        r = self.sim("--boot-from-flash", "--flash", str(flash))
        assert r.returncode == 0, r.stderr
        m = BOOT_RE.search(r.stdout)
        assert m, f"no boot line in {r.stdout!r}"
        return {
            "rc": int(m[1]),
            "reason": m[2],
            "set": m[3],
            "entries": int(m[4]),
            "hash": m[5],
            "crc": m[6],
            "run": self.tmp / f"o{self.n}" / "run.bin",
        }


@pytest.fixture
def rig(tmp_path):
    return Rig(tmp_path)


def test_garbage_flash_is_ignored_with_a_reason(rig, tmp_path):
    flash = tmp_path / "garbage.bin"
    flash.write_bytes(np.random.default_rng(5).integers(0, 256, 32768, dtype=np.uint8).tobytes())
    b = rig.boot(flash)
    assert b["rc"] < 0 and b["reason"] not in ("ok", "?") and b["entries"] == 0
    run = read_run(b["run"])
    assert np.all(np.asarray(run["status_bits"], dtype=np.uint32) & (1 << STATUS_NO_GAINS)), "NO_GAINS not reported"
    assert np.all(run["safety_state"] == 0)


def test_blank_flash_boots_without_gains(rig, tmp_path):
    b = rig.boot(tmp_path / "blank.bin")
    assert b["rc"] < 0 and b["entries"] == 0


@pytest.mark.slow
def test_power_loss_at_every_step_of_a_save_leaves_old_or_new(rig, tmp_path):
    base = tmp_path / "base.bin"
    r = rig.save(base, OLD)
    assert "save: ok" in r.stdout, r.stderr.strip()
    old = rig.boot(base)
    full = tmp_path / "full.bin"
    shutil.copy(base, full)
    assert "save: ok" in rig.save(full, NEW).stdout
    new = rig.boot(full)
    assert old["rc"] == 0 and new["rc"] == 0 and old["crc"] != new["crc"]
    record = 16 + 23076 + 4
    # every step: before/after the erase, every header and CRC byte, a stride through the body
    cuts = sorted({0, 1, *range(2, 2 + 17), *range(2 + 16, record, 97), *range(record - 4, record + 2)})
    for cut in cuts:
        f = tmp_path / "cut.bin"
        shutil.copy(base, f)
        r = rig.save(f, NEW, cut)
        assert r.returncode in (0, 75), r.stderr
        b = rig.boot(f)
        assert b["rc"] == 0, f"cut at {cut}: no valid set ({b['reason']})"
        assert b["crc"] in (old["crc"], new["crc"]), f"cut at {cut}: a mixture was loaded"
        if r.returncode == 75:
            assert b["crc"] == old["crc"], f"cut at {cut}: an interrupted save was loaded"


def test_corrupted_newest_slot_falls_back_to_the_other(rig, tmp_path):
    f = tmp_path / "two.bin"
    assert "save: ok" in rig.save(f, OLD).stdout
    assert "save: ok" in rig.save(f, NEW).stdout
    data = bytearray(f.read_bytes())
    data[HOST_SLOT_BYTES + 100] ^= 0x40  # slot B holds the newer record
    f.write_bytes(bytes(data))
    b = rig.boot(f)
    assert b["rc"] == 0 and b["set"].startswith(load_gainset(OLD).name[:8]), b
    data[100] ^= 0x40  # now slot A too
    f.write_bytes(bytes(data))
    b = rig.boot(f)
    assert b["rc"] < 0 and b["entries"] == 0 and b["reason"] != "ok"
