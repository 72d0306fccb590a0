"""Helpers shared by CLI verbs: common options, JSON output, output folders."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from .errors import UserError
from .paths import DEFAULT_MODEL


def add_verb(sub, doc: str, **fields):
    """Add a verb's parser, its texts taken from the verb module's docstring.

    The docstring's first line is the verb's command in double backquotes, a colon and its
    line in ``aeroctl --help`` (e.g. ``aeroctl save``: save the active gain set to flash); the
    paragraphs after it are the verb's ``--help`` description, so what a verb does is written
    once, where a reader of the code looks.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The ``aeroctl`` sub-parsers (what a verb module's ``register`` gets).
    doc : str
        The verb module's ``__doc__``.
    **fields
        Values for ``{name}`` fields of the description (e.g. a limit read from the policy
        table), filled in with ``str.format``.

    Returns
    -------
    argparse.ArgumentParser
        The verb's parser, to add its options to.
    """
    import re

    first, _, rest = doc.strip().partition("\n")
    m = re.fullmatch(r"``aeroctl (\S+)[^`]*``: (.+)", first.strip())
    if m is None:
        raise ValueError(f"a verb module's docstring starts with ``aeroctl NAME``: HELP, got {first!r}")
    description = " ".join(rest.split())
    return sub.add_parser(
        m.group(1), help=m.group(2), description=description.format(**fields) if fields else description
    )


def add_model_arg(parser, default: str | None = str(DEFAULT_MODEL), help_default: str = "") -> None:
    """``--model FILE``: every verb that needs a rig model takes it, with the same default.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser.
    default : str or None
        The default file (``None``: the caller picks one, e.g. a scenario file's).
    help_default : str
        How ``--help`` names the default, when it is not the committed model.
    """
    parser.add_argument(
        "--model",
        metavar="FILE",
        default=default,
        help=f"rig model file (default: {help_default or 'gains/models/nata-1997.toml'})",
    )


def add_sweep_range_args(parser, umax_default: float) -> None:
    """``--umin U`` and ``--umax U``: the airspeed range of an eigenvalue sweep [m/s].

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser (``aeroctl flutter``, ``aeroctl closedloop``).
    umax_default : float
        The default upper end [m/s]; the lower end defaults to 0.5.
    """
    parser.add_argument(
        "--umin", type=finite_float, default=0.5, metavar="U", help="lowest airspeed of the sweep [m/s] (default 0.5)"
    )
    parser.add_argument(
        "--umax",
        type=finite_float,
        default=umax_default,
        metavar="U",
        help=f"highest airspeed of the sweep [m/s] (default {umax_default:g})",
    )


def add_json_arg(parser) -> None:
    """``--json``: print the verb's result as JSON on stdout instead of text.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser.
    """
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout (stable keys)")


def print_json(obj) -> None:
    """Print JSON with NaN/inf written as null, so every consumer can parse it.

    Parameters
    ----------
    obj : dict or list
        JSON-able values (floats, ints, strings, lists, tuples, dicts).
    """

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    json.dump(clean(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def output_dir(path: str) -> Path:
    """Create (if needed) and return an output folder, or fail with a one-line error.

    Parameters
    ----------
    path : str
        The folder, as the user gave it with ``--out``.

    Returns
    -------
    Path
        The folder, existing.
    """
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {path}: cannot create folder: {exc.strerror}") from None
    if not p.is_dir():
        raise UserError(f"--out {path}: not a folder")
    return p


def number_type(cast=float, lo=None, hi=None, lo_open: bool = False, unit: str = "", hint: str = ""):
    """An argparse type: ``cast(text)`` (int or float), finite, in [lo, hi].

    Otherwise a usage error naming the range (``hint`` added when it cannot be read at all,
    e.g. where a default comes from).

    Parameters
    ----------
    cast : type
        ``int`` or ``float``.
    lo, hi : number or None
        Bounds (None: unbounded on that side).
    lo_open : bool
        Exclude ``lo`` itself.
    unit : str
        Unit named in the errors, e.g. ``"s"``.
    hint : str
        Appended to the error when the text is not a number at all.

    Returns
    -------
    callable(str)
        The parser for ``add_argument(type=...)``.
    """
    import argparse

    word = "a whole number" if cast is int else "a number"
    fmt = (lambda x: f"{x}") if cast is int else (lambda x: f"{x:g}")
    rng = f"{'(' if lo_open else '['}{fmt(lo)}, {fmt(hi)}]" if lo is not None and hi is not None else None

    def parse(text: str):
        try:
            v = cast(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(
                f"want {word}{' [' + unit + ']' if unit else ''}, got {text!r}{hint}"
            ) from None
        low_bad = lo is not None and (v <= lo if lo_open else v < lo)
        if not math.isfinite(v) or low_bad or (hi is not None and v > hi):
            where = (
                f"in {rng}" if rng else (f"> {fmt(lo)}" if lo_open else f">= {fmt(lo)}") if lo is not None else "finite"
            )
            raise argparse.ArgumentTypeError(f"must be {where}{' ' + unit if unit else ''}, got {text!r}")
        return v

    return parse


def finite_float(text: str) -> float:
    """argparse type: a finite float (so 'nan' and 'inf' are usage errors).

    Parameters
    ----------
    text : str
        The argument's text.

    Returns
    -------
    float
        The value, finite.
    """
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def parse_number(text: str, where: str) -> float:
    """A finite number from a piece of an option's text, or a one-line :class:`UserError`.

    Parameters
    ----------
    text : str
        The piece to read, e.g. ``"0.01"`` of ``--ic h=0.01``.
    where : str
        What the error names first, e.g. ``"--ic: h"``.

    Returns
    -------
    float
        The number read.
    """
    try:
        v = float(text)
    except ValueError:
        raise UserError(f"{where}: not a number: {text!r}") from None
    if not math.isfinite(v):
        raise UserError(f"{where}: must be finite: {text!r}")
    return v


def parse_pair(
    text: str, where: str, sep: str, want: str, lo: float, hi: float, ordered: bool = False
) -> tuple[float, float]:
    """Two numbers in [lo, hi] from an option's ``A<sep>B``, or a one-line :class:`UserError`.

    Parameters
    ----------
    text : str
        The option's text, e.g. ``"1,1"`` or ``"0:1"``.
    where : str
        The option, as the error names it (``"--noise"``).
    sep : str
        The separator between the two numbers.
    want : str
        What the option takes, for the error when it is not numbers (``"NH,NA counts"``).
    lo, hi : float
        The range both numbers must lie in.
    ordered : bool
        A range: A <= B, and one number A stands for A<sep>A.

    Returns
    -------
    (float, float)
        A and B.
    """
    try:
        v = tuple(float(p) for p in text.split(sep))
    except ValueError:
        raise UserError(f"{where}: want {want}, got {text!r}") from None
    if ordered and len(v) == 1:
        v = v * 2
    if ordered and not (len(v) == 2 and lo <= v[0] <= v[1] <= hi):
        raise UserError(f"{where}: want {lo:g} <= A <= B <= {hi:g}, got {text!r}")
    if len(v) != 2 or not all(lo <= x <= hi for x in v):
        raise UserError(f"{where}: want two numbers in [{lo:g}, {hi:g}], got {text!r}")
    return v


def tool_main(
    argv: list[str] | None,
    usage: str,
    counts: tuple[int, ...],
    run,
    prog: str,
    error_exit: int | None = None,
    no_options: bool = False,
) -> int:
    """The ``main`` of a ``python -m aeroctl.X`` build tool: check the argument count, run,
    and turn a :class:`UserError` into one line on stderr.

    Parameters
    ----------
    argv : list of str or None
        The arguments (None: ``sys.argv[1:]``).
    usage : str
        The usage line printed for a wrong argument count, e.g.
        ``"python -m aeroctl.boardcodegen BOARD.toml OUT_DIR"``.
    counts : tuple of int
        The argument counts the tool takes.
    run : callable
        Called with the arguments; what it prints goes to stdout.
    prog : str
        The name the error line starts with (``"boardcodegen"`` gives
        ``boardcodegen: error: ...``).
    error_exit : int or None
        The exit code for a :class:`UserError` (None: the error's own ``exit_code``).
    no_options : bool
        Also refuse a first argument that starts with ``-`` (as a usage error).

    Returns
    -------
    int
        0 when ``run`` succeeds, 2 on a usage error, else ``error_exit``.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) not in counts or (no_options and args[0].startswith("-")):
        print(f"usage: {usage}", file=sys.stderr)
        return 2
    try:
        run(*args)
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return exc.exit_code if error_exit is None else error_exit
    return 0
