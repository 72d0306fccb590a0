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
