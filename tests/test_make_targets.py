"""The build's user interface: every make target named in a rule with a `## help` text is
phony, and every phony target has a help text (so `make help` lists them all)."""

import re

from aeroctl.paths import REPO_ROOT


def _makefiles() -> list[str]:
    return [(REPO_ROOT / "Makefile").read_text()] + [p.read_text() for p in sorted((REPO_ROOT / "mk").glob("*.mk"))]


def test_every_phony_target_is_in_make_help_and_every_listed_target_is_phony():
    phony, helped = set(), set()
    for text in _makefiles():
        for m in re.finditer(r"^\.PHONY:(.*)$", text, re.M):
            phony |= set(m.group(1).split())
        helped |= set(re.findall(r"^([a-zA-Z0-9_-]+):.*## ", text, re.M))
    assert phony, "no .PHONY line found"
    assert not phony - helped, f"phony targets without a '## help' text: {sorted(phony - helped)}"
    assert not helped - phony, f"targets listed by make help but not phony: {sorted(helped - phony)}"


def _make(build, *args):
    import subprocess

    return subprocess.run(["make", "-s", f"BUILD={build}", *args], cwd=REPO_ROOT, capture_output=True, text=True)


def test_an_object_built_with_other_flags_is_rebuilt(tmp_path):
    """Make compares file times only: without the build-flags stamp an object compiled with
    other flags stayed 'up to date' and was linked as if current. In a scratch build folder
    (the venv set-up stamp made by hand, so nothing is installed): one core object, then
    make -q (exit 1 = something to remake) with a changed flag variable, back to the flags it
    was built with, and rebuilt."""
    build = tmp_path / "build"
    build.mkdir()
    (build / ".setup.stamp").touch()
    obj = build / "host" / "core" / "opt" / "enc.o"
    built = _make(build, str(obj))
    assert built.returncode == 0, built.stderr
    assert _make(build, "-q", str(obj)).returncode == 0, "just built, yet make -q wants to remake it"
    stamp = build / ".build-flags"
    flags = stamp.read_text() if stamp.exists() else None
    other = _make(build, "-q", str(obj), "CSTD_FLAGS=-std=c11 -Wall -Wextra -Werror -ffp-contract=off -DOTHER_FLAGS")
    assert other.returncode == 1, "a changed CSTD_FLAGS left the object up to date"
    assert stamp.read_text() != flags
    # the stamp now holds the other flags: the object (built with the old ones) is stale until rebuilt
    assert _make(build, "-q", str(obj)).returncode == 1
    assert _make(build, str(obj)).returncode == 0
    assert _make(build, "-q", str(obj)).returncode == 0
    assert stamp.read_text() == flags
