"""The ``aeroctl`` command line: one sub-command per module in :mod:`aeroctl.verbs`.

Start-up: ``aeroctl VERB ...`` imports only that verb's module (and every verb module imports
numerical libraries only inside the function that computes), so a verb, its ``--help``
included, starts in well under 0.3 s (``make bench`` measures ``aeroctl status --help``).
``aeroctl``, ``aeroctl --help`` or an unknown verb load every verb to list them."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from . import __version__, verbs
from .errors import UserError


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line, with a pointer to ``--help``."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser(verb_names: tuple[str, ...] | None = None, description: str | None = None) -> argparse.ArgumentParser:
    """Collect the verb modules' sub-parsers into one parser.

    Parameters
    ----------
    verb_names : tuple of str or None
        The verb modules to register (default: every module in :mod:`aeroctl.verbs`).
    description : str or None
        The top-level ``--help`` text (default: the ground station's).

    Returns
    -------
    argparse.ArgumentParser
        The ``aeroctl`` parser; its one-line usage errors exit 2.
    """
    parser = _Parser(
        prog="aeroctl",
        description=description
        or "Ground station of the aeroctl flutter-suppression rig: "
        "analyse flutter, design gains, simulate, and talk to the firmware.",
    )
    parser.add_argument("--version", action="version", version=f"aeroctl {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    sub.required = True
    if verb_names is None:
        verb_names = all_verbs()
    for name in verb_names:
        importlib.import_module(f"{verbs.__name__}.{name}").register(sub)
    return parser


def all_verbs() -> tuple[str, ...]:
    """Every verb module's name (without importing any).

    Returns
    -------
    tuple of str
        The module names of :mod:`aeroctl.verbs`, sorted, private ones left out.
    """
    return tuple(
        m.name for m in sorted(pkgutil.iter_modules(verbs.__path__), key=lambda m: m.name) if not m.name.startswith("_")
    )


def _requested_verb(argv: list[str], names: tuple[str, ...]) -> str | None:
    """The verb of a command line (its first word, when it names one), else None."""
    first = argv[0] if argv else None
    return first if first in names else None


def _quiet_broken_pipe() -> int:
    """stdout's reader went away (``aeroctl status | head -1``): no traceback, and none at the
    interpreter's final flush either; exit like a tool killed by SIGPIPE."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 141


def main(
    argv: list[str] | None = None, verb_names: tuple[str, ...] | None = None, description: str | None = None
) -> int:
    """Entry point of the console script.

    Imports only the verb asked for (all of them for ``--help`` or an unknown verb), runs it
    and turns a :class:`UserError` into one line on stderr and its exit code.

    Parameters
    ----------
    argv : list of str or None
        The arguments (default ``sys.argv[1:]``).
    verb_names : tuple of str or None
        The verbs offered (default: all; ``aeroctl.ops.cli`` offers the ops verbs alone).
    description : str or None
        The top-level ``--help`` text.

    Returns
    -------
    int
        The process exit code (130 on Ctrl-C, 141 when stdout's reader went away).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    names = all_verbs() if verb_names is None else verb_names
    verb = _requested_verb(argv, names)
    try:
        args = build_parser((verb,) if verb else names, description).parse_args(argv)
        try:
            rc = int(args.func(args) or 0)
            sys.stdout.flush()
            return rc
        except UserError as exc:
            sys.stderr.write(f"aeroctl {args.verb}: error: {exc}\n")
            return exc.exit_code
        except KeyboardInterrupt:
            sys.stderr.write(f"aeroctl {args.verb}: interrupted\n")
            return 130
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except SystemExit:  # --help, --version, usage errors: their text is still in the buffer
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            return _quiet_broken_pipe()
        raise


if __name__ == "__main__":
    sys.exit(main())
