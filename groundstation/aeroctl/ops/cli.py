"""``python -m aeroctl.ops.cli VERB ...``: the ops verbs alone, same behaviour as ``aeroctl VERB``
but without importing the analysis verbs (scipy/control), so a tool starts in well under a
second (the tests and the bridge/log terminals use it on a loaded machine)."""

from __future__ import annotations

import sys

from .. import cli

VERBS = (
    "airspeed",
    "arm",
    "bridge",
    "disarm",
    "excite",
    "keygen",
    "log",
    "plot",
    "reset",
    "save",
    "status",
    "telemetry",
    "upload",
)


def main(argv: list[str] | None = None) -> int:
    """``python -m aeroctl.ops.cli VERB ...``: :func:`aeroctl.cli.main` with the ops verbs only.

    Parameters
    ----------
    argv : list of str or None
        The verb and its options (default: the command line).

    Returns
    -------
    int
        The verb's exit code.
    """
    return cli.main(argv, VERBS, "aeroctl ground-station operations")


if __name__ == "__main__":
    sys.exit(main())
