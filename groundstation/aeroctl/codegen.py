"""Render a gain-set file to a C header (``static const gains_set_t``), deterministically.

Standard library only (plus the stdlib-only gain-set loader), so the firmware build never needs
numpy or python-control. Same input, byte-identical output: no timestamp, fixed ordering;
floats are float32 printed ``%.9g`` (exact round trip), plus the int32 Q-format copies, the
entry digests exactly as ``firmware/core/gains.c`` computes them and the set hash (SHA-256 of
the gain-set file's bytes).

Usage: ``python -m aeroctl.codegen IN.toml OUT.h [SYMBOL]`` (SYMBOL default ``gains_default``).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .errors import UserError
from .gainset import (
    FW_MAX_ENTRIES,
    FW_MAX_STATES,
    FW_N_OUT,
    QKEYS,
    entry_digest,
    entry_f32_arrays,
    entry_q_arrays,
    f32_text,
    load_gainset,
)

SYMBOL = "gains_default"


def _bytes_init(b: bytes) -> str:
    return "{ " + ", ".join(f"0x{x:02x}" for x in b) + " }"


def _by_columns(vals: list, rows: int, cols: int) -> list:
    """A row-major rows x cols array in column-major order (element [c * rows + r] is row r, column c)."""
    return [vals[r * cols + c] for c in range(cols) for r in range(rows)]


def _array_init(values, fmt, per_line: int, indent: str) -> str:
    """C initialiser of a flat array, trailing zeros left out (C zero-fills them)."""
    vals = list(values)
    while vals and vals[-1] == 0:
        vals.pop()
    if not vals:
        return "{ 0 }"
    lines = []
    for i in range(0, len(vals), per_line):
        lines.append(indent + "    " + ", ".join(fmt(v) for v in vals[i : i + per_line]) + ",")
    return "{\n" + "\n".join(lines) + "\n" + indent + "}"


def _int_text(v: int) -> str:
    return "(-2147483647 - 1)" if v == -2147483648 else str(v)


def source_label(path: str | Path) -> str:
    """The source file as written in the banner: relative to the repository when inside it.

    Parameters
    ----------
    path : str or Path
        The gain-set file.

    Returns
    -------
    str
        ``gains/sets/NAME.toml`` for a file in the repository, else the file name alone.
    """
    p = Path(path).resolve()
    root = Path(__file__).resolve().parents[2]
    try:
        return p.relative_to(root).as_posix()
    except ValueError:
        return p.name


def render_header(path: str | Path, symbol: str = SYMBOL) -> str:
    """C header text for a gain-set file. Refuses sets the firmware cannot hold.

    Parameters
    ----------
    path : str or Path
        The gain-set file (loaded and validated by :func:`aeroctl.gainset.load_gainset`).
    symbol : str
        Name of the C object the header defines.

    Returns
    -------
    str
        The header: a banner with the source and its content hash (no timestamp), then the
        set as a ``gains_set_t`` initialiser.
    """
    gs = load_gainset(path, verify=False)  # stdlib only (the firmware build); verbs verify
    if len(gs.entries) > FW_MAX_ENTRIES:
        raise UserError(
            f"gain set {path}: {len(gs.entries)} entries, the firmware holds at most "
            f"{FW_MAX_ENTRIES} (GAINS_MAX_ENTRIES); design a coarser schedule"
        )
    if gs.n_states > FW_MAX_STATES:
        raise UserError(f"gain set {path}: {gs.n_states} states > GAINS_MAX_STATES")
    if not symbol.isidentifier():
        raise UserError(f"symbol {symbol!r} is not a C identifier")
    guard = f"AEROCTL_GEN_{symbol.upper()}_H"
    set_hash = gs.set_hash()
    out = [
        f"/* Gain set \"{gs.name}\" rendered for the firmware by aeroctl.codegen: do not edit. */",
        "/*",
        f" * source:          {source_label(path)}",
        f" * content sha256:  {gs.content_sha256}",
        f" * file sha256:     {set_hash.hex()}  (.hash, reported by the firmware)",
        f" * rig model:       {gs.meta['model_name']} ({gs.meta['model_file']}, "
        f"sha256 {gs.meta['model_sha256'][:16]}...)",
        f" * tick:            {gs.tick_hz!r} Hz, {gs.n_states} states, {len(gs.entries)} entries",
        " * Conventions: u = -K x^;  x^+ = Phi x^ + Gamma u + L (y - C x^)  (predictor form);",
        " * y = [h_m, alpha_rad]. Floats are float32 (%.9g), X_q = round(X * 2^q.x) in int32.",
        " */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        '#include "gains.h"',
        "",
        f"static const gains_set_t {symbol} = {{",
        f"    .name = \"{gs.name}\",",
        f"    .hash = {_bytes_init(set_hash)},",
        f"    .n_entries = {len(gs.entries)},",
        "    .entry = {",
    ]
    ind = "            "
    for k, e in enumerate(gs.entries):
        fa, qa = entry_f32_arrays(e), entry_q_arrays(e)
        out += [
            f"        [{k}] = {{",
            f"{ind}.n_states = {e.n_states},",
            f"{ind}.airspeed_lo_m_s = {f32_text(e.airspeed_lo_mps)},",
            f"{ind}.airspeed_hi_m_s = {f32_text(e.airspeed_hi_mps)},",
            f"{ind}.design_airspeed_m_s = {f32_text(e.design_airspeed_mps)},",
            f"{ind}.tick_hz = {f32_text(e.tick_hz)},",
        ]
        # the store holds Phi and L by columns (firmware/core/gains.h: PhiT, LT)
        ns = FW_MAX_STATES
        fa["PhiT"], fa["LT"] = _by_columns(fa["Phi"], ns, ns), _by_columns(fa["L"], ns, FW_N_OUT)
        for key in ("PhiT", "Gamma", "LT", "C", "K"):
            out.append(f"{ind}.{key} = {_array_init(fa[key], f32_text, 4, ind)},")
        out.append(f"{ind}.q = {{ " + ", ".join(f".{q} = {e.q[q]}" for q in QKEYS) + " },")
        for key in ("Phi", "Gamma", "L", "C", "K"):
            out.append(f"{ind}.{key}_q = {_array_init(qa[key], _int_text, 6, ind)},")
        out.append(f"{ind}.digest = {_bytes_init(entry_digest(e))},")
        out.append("        },")
    out += ["    },", "};", "", f"#endif /* {guard} */", ""]
    return "\n".join(out)


def write_header(src: str | Path, dst: str | Path, symbol: str = SYMBOL) -> Path:
    """Render and write atomically (temp file + rename); unchanged output keeps its mtime.

    Parameters
    ----------
    src : str or Path
        The gain-set file.
    dst : str or Path
        The header to write.
    symbol : str
        Name of the C object, as in :func:`render_header`.

    Returns
    -------
    Path
        ``dst``.
    """
    text = render_header(src, symbol)
    d = Path(dst)
    if not d.parent.is_dir():
        raise UserError(f"{d}: folder {d.parent} does not exist")
    if d.exists() and d.read_text() == text:
        return d
    fd, tmp = tempfile.mkstemp(prefix=f".{d.name}.", dir=d.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, d)
    return d


def main(argv: list[str] | None = None) -> int:
    """``python -m aeroctl.codegen IN.toml OUT.h [SYMBOL]``: one gain set as a C header.

    Parameters
    ----------
    argv : list of str or None
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0, or 2 with one line on stderr for bad input.
    """
    from .cliutil import tool_main

    return tool_main(
        argv,
        "python -m aeroctl.codegen IN.toml OUT.h [SYMBOL]",
        (2, 3),
        write_header,
        "aeroctl codegen",
        no_options=True,
    )


if __name__ == "__main__":
    sys.exit(main())
