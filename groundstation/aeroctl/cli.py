"""The ``aeroctl`` command line: one sub-command per module in :mod:`aeroctl.verbs`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, verbs
from .errors import UserError


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line, with a pointer to ``--help``."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser(verb_names: tuple[str, ...] | None = None,
                 description: str | None = None) -> argparse.ArgumentParser:
    """Collect the verb modules' sub-parsers (every module in :mod:`aeroctl.verbs`, or only
    ``verb_names``) into one parser."""
    parser = _Parser(
        prog="aeroctl",
        description=description or "Ground station of the aeroctl flutter-suppression rig: "
        "analyse flutter, design gains, simulate, and talk to the firmware.",
    )
    parser.add_argument("--version", action="version", version=f"aeroctl {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    sub.required = True
    if verb_names is None:
        verb_names = tuple(m.name for m in sorted(pkgutil.iter_modules(verbs.__path__), key=lambda m: m.name)
                           if not m.name.startswith("_"))
    for name in verb_names:
        importlib.import_module(f"{verbs.__name__}.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None, verb_names: tuple[str, ...] | None = None,
         description: str | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    args = build_parser(verb_names, description).parse_args(argv)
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
