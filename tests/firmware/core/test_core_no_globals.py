"""The firmware core holds no file-scope mutable state and never allocates: checked on the
objects that go into the host libraries with nm."""

import subprocess

import pytest

from core_ctypes import ROOT

OBJ_DIR = ROOT / "build" / "host" / "core" / "opt"
ALLOC = {"malloc", "free", "calloc", "realloc", "aligned_alloc", "posix_memalign"}


def _objects():
    objs = sorted(OBJ_DIR.glob("*.o"))
    assert objs, f"no objects in {OBJ_DIR}: run `make core`"
    return objs


@pytest.mark.parametrize("obj", _objects() if OBJ_DIR.exists() else [], ids=lambda p: p.name)
def test_object_has_no_data_or_bss_and_no_allocator(obj):
    out = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    bad, alloc = [], []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1] in "BbDdCcGgSs":
            bad.append(line)
        if len(parts) == 2 and parts[0] == "U" and parts[1] in ALLOC:
            alloc.append(parts[1])
    assert not bad, f"{obj.name} has mutable file-scope state: {bad}"
    assert not alloc, f"{obj.name} calls the allocator: {alloc}"


def test_all_core_modules_were_checked():
    names = {p.stem for p in _objects()}
    for m in (
        "app",
        "ctl",
        "ctl_fixed",
        "ctl_float",
        "enc",
        "exc",
        "gains",
        "obs",
        "obs_fixed",
        "obs_float",
        "safety",
        "servo",
        "link",
        "app_rig",
        "replay_store",
    ):
        assert m in names
