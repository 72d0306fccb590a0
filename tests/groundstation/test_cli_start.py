"""Verbs that fit a person's hands: `aeroctl VERB` loads only that verb (no numerical library
for a verb that does not compute, its --help included), and output into a closed pipe ends
quietly. (The start time itself is measured by `make bench`, not asserted here.)"""

from __future__ import annotations

import os
import subprocess
import sys

from aeroctl.paths import REPO_ROOT

PROBE = """
import sys
from aeroctl.cli import main
try:
    main([{verb!r}, "--help"])
except SystemExit:
    pass
heavy = sorted(m for m in ("numpy", "scipy", "control", "matplotlib", "rerun") if m in sys.modules)
print(",".join(heavy) or "none", file=sys.stderr)
"""


def _heavy_modules(verb: str) -> str:
    r = subprocess.run(
        [sys.executable, "-c", PROBE.format(verb=verb)], capture_output=True, text=True, cwd=REPO_ROOT, timeout=120
    )
    return r.stderr.strip().splitlines()[-1]


def test_operation_verbs_start_without_numerical_libraries():
    for verb in (
        "status",
        "arm",
        "disarm",
        "reset",
        "upload",
        "bridge",
        "log",
        "telemetry",
        "save",
        "airspeed",
        "excite",
        "flutter",
        "identify",
    ):
        assert _heavy_modules(verb) == "none", verb


def test_output_into_a_closed_pipe_ends_without_a_traceback():
    for argv in (["status", "--help"], ["--help"], ["keygen", "--help"]):
        rd, wr = os.pipe()
        os.close(rd)  # nobody reads: the first write fails with EPIPE
        try:
            r = subprocess.run(
                [sys.executable, "-m", "aeroctl", *argv],
                stdout=wr,
                stderr=subprocess.PIPE,
                text=True,
                cwd=REPO_ROOT,
                timeout=120,
            )
        finally:
            os.close(wr)
        assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, (argv, r.stderr)
        assert r.returncode in (0, 141), (argv, r.returncode)


def test_identify_verb_lists_the_damping_models_of_the_library():
    from aeroctl.identify import DAMPING_MODELS as LIB
    from aeroctl.verbs.identify import DAMPING_MODELS

    assert DAMPING_MODELS == LIB
