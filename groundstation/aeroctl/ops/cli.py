"""``python -m aeroctl.ops.cli VERB ...``: the ops verbs alone, same behaviour as ``aeroctl VERB``
but without importing the analysis verbs (scipy/control), so a tool starts in well under a
second (the tests and the bridge/log terminals use it on a loaded machine)."""

from __future__ import annotations

import importlib
import sys

from ..cli import _Parser
from ..errors import UserError

VERBS = ("airspeed", "arm", "bridge", "disarm", "excite", "keygen", "log", "plot", "save",
         "status", "upload")


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="aeroctl", description="aeroctl ground-station operations")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    sub.required = True
    for name in VERBS:
        importlib.import_module(f"aeroctl.verbs.{name}").register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        sys.stderr.write(f"aeroctl {args.verb}: error: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"aeroctl {args.verb}: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
