"""Gain-set files (``gains/sets/*.toml``): the one loader, the writer, quantisation, firmware digests.

A gain set is reviewed text: metadata (rig model file and its hash, tick, weights and noise
covariances, tool versions), then one ``[[entry]]`` per schedule point with its airspeed
interval, the float matrices, their Q-format copies and the checks computed from the quantised
numbers, and finally a SHA-256 over a canonical form of everything else. It is never edited:
a change is a new file.

This module imports only the standard library, so ``aeroctl.codegen`` (and the firmware build
that runs it) never needs numpy or python-control.

Conventions (python-control, stated once and checked on load)::

    u   = -K x^                                   (control.dlqr on (Phi, Gamma))
    x^+ = Phi x^ + Gamma u + L (y - C x^)         (one-step predictor, L = Phi P C' (C P C' + R)^-1)
    y   = [h_m, alpha_rad]                        (C selects states 0 and 1)

Quantisation (shared with ``firmware/core/gains.c``): ``X_q = round(X * 2^f)``, rounding half
away from zero, saturating to int32; a file whose quantised copy saturates is refused, because
the firmware refuses it too.

Example
-------
>>> from aeroctl.gainset import load_gainset
>>> gs = load_gainset("gains/sets/paper-19p06.toml")         # doctest: +SKIP
>>> gs.entry_for(16.0).design_airspeed_mps                    # doctest: +SKIP
19.06
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import struct
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import UserError
from .fileio import read_text_file

FORMAT = "aeroctl-gainset-1"
# The state contract, by state count (aeroctl.model takes its STATE_NAMES_12/_8 from here; this
# module needs no numpy).
STATE_NAMES = {
    12: (
        "h",
        "alpha",
        "beta",
        "h_dot",
        "alpha_dot",
        "beta_dot",
        "zeta_h1",
        "zeta_alpha1",
        "zeta_beta1",
        "zeta_h2",
        "zeta_alpha2",
        "zeta_beta2",
    ),
    8: ("h", "alpha", "beta", "h_dot", "alpha_dot", "beta_dot", "w1", "w2"),
}
OUTPUT_NAMES = ("h", "alpha")
INPUT_NAMES = ("beta_com",)
CONVENTIONS = {
    "feedback": "u = -K xhat",
    "observer": "xhat+ = Phi xhat + Gamma u + L (y - C xhat)",
    "observer_gain": "predictor: L = Phi P C' (C P C' + R)^-1",
    "discretisation": "zoh",
    "quantisation": "round half away from zero of float32(x)*2^f, int32, saturating",
}
QKEYS = ("phi", "gamma", "l", "c", "k", "x", "y", "u")
# Firmware limits (firmware/core/gains.h): GAINS_MAX_STATES, GAINS_MAX_ENTRIES, GAINS_NAME_LEN.
FW_MAX_STATES = 16
FW_N_OUT = 2
FW_MAX_ENTRIES = 8
FW_NAME_LEN = 32
MAX_FILE_ENTRIES = 64
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,30}$")
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


# ---------------------------------------------------------------------------------------------
# Quantisation and float32 (shared by design, loader, codegen, protocol)


def quantize(x: float, frac_bits: int) -> int:
    """round(float32(x) * 2^frac_bits), half away from zero, saturated to int32.

    The value is rounded to float32 first because the firmware quantises the float32 matrices
    it receives (``gains_entry_finalize``): the design tool, the gain file, the generated header
    and the firmware must hold the very same integers, so one rule serves all of them.
    Scaling: ``math.ldexp`` is exact, so the only error is the final rounding (<= 0.5 LSB);
    |x| 2^f >= 2^31 saturates to INT32_MAX / INT32_MIN (as ``q_from_float`` in core_q.h).

    Parameters
    ----------
    x : float
        The value.
    frac_bits : int
        Fractional bits of the Q format.

    Returns
    -------
    int
        The int32 fixed-point value.
    """
    v = math.ldexp(f32(x), frac_bits)
    r = math.floor(abs(v) + 0.5)
    r = r if v >= 0 else -r
    return int(max(INT32_MIN, min(INT32_MAX, r)))


def dequantize(q: int, frac_bits: int) -> float:
    """q * 2^-frac_bits (exact in double for int32 q).

    Parameters
    ----------
    q : int
        A fixed-point value.
    frac_bits : int
        Its fractional bits.

    Returns
    -------
    float
        The value it stands for.
    """
    return math.ldexp(float(q), -frac_bits)


def f32(x: float) -> float:
    """x rounded to the nearest float32 (returned as a Python float, exactly representable).

    Parameters
    ----------
    x : float
        A double.

    Returns
    -------
    float
        float32(x).
    """
    return struct.unpack("<f", struct.pack("<f", x))[0]


def f32_text(x: float) -> str:
    """A C float literal for float32(x), "%.9g" so it round-trips exactly, e.g. ``1.0f``.

    Parameters
    ----------
    x : float
        The value; it must be finite as a float32 (a :class:`UserError` otherwise).

    Returns
    -------
    str
        The literal.
    """
    v = f32(x)
    if not math.isfinite(v):
        raise UserError(f"value {x!r} is not a finite float32")
    s = "%.9g" % v
    if not any(ch in s for ch in ".eE"):
        s += ".0"
    return s + "f"


# ---------------------------------------------------------------------------------------------
# Data


@dataclass(frozen=True)
class GainEntry:
    """One schedule point: a discrete observer + feedback design valid on [lo, hi) m/s.

    Matrices are tuples of floats (row-major tuples of rows for 2-D): ``Phi`` n x n,
    ``Gamma`` n, ``L`` n x 2, ``C`` 2 x n, ``K`` n. ``q`` maps QKEYS to fractional bits and
    ``quantised`` maps "Phi", "Gamma", "L", "C", "K" to the int32 copies, same shapes.
    """

    design_airspeed_mps: float
    airspeed_lo_mps: float
    airspeed_hi_mps: float
    Phi: tuple
    Gamma: tuple
    L: tuple
    C: tuple
    K: tuple
    q: dict
    quantised: dict
    checks: dict
    tick_hz: float

    @property
    def n_states(self) -> int:
        return len(self.Gamma)

    def covers(self, airspeed_mps: float) -> bool:
        """lo <= U < hi, as the firmware's ``gains_set_find``."""
        return self.airspeed_lo_mps <= airspeed_mps < self.airspeed_hi_mps

    def dequantised(self) -> dict:
        """The matrices the fixed-point build really uses, as floats (same shapes)."""
        out = {}
        for key, frac in (("Phi", "phi"), ("Gamma", "gamma"), ("L", "l"), ("C", "c"), ("K", "k")):
            out[key] = _map(self.quantised[key], lambda v, f=self.q[frac]: dequantize(v, f))
        return out


@dataclass(frozen=True)
class GainSet:
    """A validated gain-set file. ``meta`` and ``design`` are the raw tables of the file."""

    name: str
    meta: dict
    design: dict
    entries: tuple
    content_sha256: str
    file_sha256: str = ""
    source: str = ""

    @property
    def tick_hz(self) -> float:
        """The firmware tick the set was discretised at [Hz]."""
        return self.meta["tick_hz"]

    @property
    def n_states(self) -> int:
        """States of every entry's observer (12 or 8)."""
        return self.meta["n_states"]

    @property
    def design_speeds_mps(self) -> list[float]:
        """Each entry's design airspeed [m/s], in schedule order."""
        return [e.design_airspeed_mps for e in self.entries]

    @property
    def valid_range_mps(self) -> tuple[float, float]:
        """The airspeeds the set covers [m/s]: the first entry's lower end, the last one's upper end."""
        return self.entries[0].airspeed_lo_mps, self.entries[-1].airspeed_hi_mps

    def entry_for(self, airspeed_mps: float) -> GainEntry | None:
        """The entry whose interval covers the airspeed, or None (as ``gains_set_find``)."""
        for e in self.entries:
            if e.covers(airspeed_mps):
                return e
        return None

    def set_hash(self) -> bytes:
        """``gains_set_t.hash`` / ``gain_entry_t.set_hash``: SHA-256 of the file's bytes, the
        hash the firmware reports for the set it runs (``content_sha256`` is the canonical
        hash *inside* the file, covering every value but not comments or layout)."""
        return bytes.fromhex(self.file_sha256)


def _map(obj, fn):
    if isinstance(obj, (list, tuple)):
        return tuple(_map(v, fn) for v in obj)
    return fn(obj)


# ---------------------------------------------------------------------------------------------
# Firmware wire form (gains.h: gains_entry_serialize, gains_entry_digest)


def entry_f32_arrays(entry: GainEntry) -> dict[str, list[float]]:
    """An entry's numeric content as float32 row-major arrays padded to 16 states.

    This is what the protocol's ``gain_entry_t`` carries and the canonical bytes hold; the
    firmware's ``gains_entry_t`` holds Phi and L transposed (by columns: ``PhiT``, ``LT``).

    Parameters
    ----------
    entry : GainEntry
        The entry whose float matrices are copied.

    Returns
    -------
    dict of str to list of float
        ``{"Phi": 256, "Gamma": 16, "L": 32 (16 x 2), "C": 32 (2 x 16), "K": 16}`` values,
        each exactly a float32; padding is 0.0.
    """
    return _padded(entry, "float")


def entry_q_arrays(entry: GainEntry) -> dict[str, list[int]]:
    """The int32 copies, padded like :func:`entry_f32_arrays`.

    Parameters
    ----------
    entry : GainEntry
        The entry (its ``quantised`` tables).

    Returns
    -------
    dict of str to list of int
        The quantised Phi, Gamma, L, C and K, row-major, padding 0.
    """
    return _padded(entry, "int")


def _padded(entry: GainEntry, kind: str) -> dict:
    n, NS, NO = entry.n_states, FW_MAX_STATES, FW_N_OUT
    src = (
        entry.quantised
        if kind == "int"
        else {"Phi": entry.Phi, "Gamma": entry.Gamma, "L": entry.L, "C": entry.C, "K": entry.K}
    )
    conv = int if kind == "int" else f32
    zero = 0 if kind == "int" else 0.0
    Phi = [zero] * (NS * NS)
    Gamma = [zero] * NS
    L = [zero] * (NS * NO)
    C = [zero] * (NO * NS)
    K = [zero] * NS
    for i in range(n):
        for j in range(n):
            Phi[i * NS + j] = conv(src["Phi"][i][j])
        Gamma[i] = conv(src["Gamma"][i])
        K[i] = conv(src["K"][i])
        for m in range(NO):
            L[i * NO + m] = conv(src["L"][i][m])
            C[m * NS + i] = conv(src["C"][m][i])
    return {"Phi": Phi, "Gamma": Gamma, "L": L, "C": C, "K": K}


def entry_wire_bytes(entry: GainEntry) -> bytes:
    """The canonical bytes of ``gains_entry_serialize`` (GAINS_ENTRY_WIRE_BYTES long).

    Parameters
    ----------
    entry : GainEntry
        The entry to serialise.

    Returns
    -------
    bytes
        n_states, the interval, design airspeed and tick, the float32 matrices, the fractional
        bits and the int32 matrices, little-endian, as the firmware serialises them.
    """
    f = entry_f32_arrays(entry)
    qv = entry_q_arrays(entry)
    out = [
        struct.pack("<H", entry.n_states),
        struct.pack("<4f", entry.airspeed_lo_mps, entry.airspeed_hi_mps, entry.design_airspeed_mps, entry.tick_hz),
    ]
    for key in ("Phi", "Gamma", "L", "C", "K"):
        out.append(struct.pack(f"<{len(f[key])}f", *f[key]))
    out.append(struct.pack("<8b", *(entry.q[k] for k in QKEYS)))
    for key in ("Phi", "Gamma", "L", "C", "K"):
        out.append(struct.pack(f"<{len(qv[key])}i", *qv[key]))
    return b"".join(out)


def entry_digest(entry: GainEntry) -> bytes:
    """``gains_entry_t.digest``: SHA-256 of :func:`entry_wire_bytes`.

    Parameters
    ----------
    entry : GainEntry
        The entry whose digest the firmware checks when it stages it.

    Returns
    -------
    bytes
        The 32-byte digest.
    """
    return hashlib.sha256(entry_wire_bytes(entry)).digest()


def name_bytes(name: str) -> bytes:
    """The set name as ``char name[32]``, NUL padded.

    Parameters
    ----------
    name : str
        The set's name (ASCII, at most 31 characters).

    Returns
    -------
    bytes
        32 bytes.
    """
    raw = name.encode("ascii")
    return raw + b"\0" * (FW_NAME_LEN - len(raw))


# ---------------------------------------------------------------------------------------------
# Canonical form, writing


def canonical_bytes(doc: dict) -> bytes:
    """Canonical form of a gain-set document without its ``[hash]`` table.

    Sorted-key compact JSON; floats are written by ``repr`` (exact round trip), ints stay ints.

    Parameters
    ----------
    doc : dict
        The document (as parsed from TOML, or as :func:`aeroctl.design.design_gainset` builds it).

    Returns
    -------
    bytes
        The bytes the content hash is taken over.
    """
    body = {k: v for k, v in doc.items() if k != "hash"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode()


def content_hash(doc: dict) -> str:
    """The content hash of a gain-set document: SHA-256 of :func:`canonical_bytes`.

    Parameters
    ----------
    doc : dict
        The document, with or without its ``[hash]`` table (which is left out).

    Returns
    -------
    str
        Hex digest, as stored in ``[hash] content_sha256``.
    """
    return hashlib.sha256(canonical_bytes(doc)).hexdigest()


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise UserError(f"gain set: refusing to write non-finite value {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=True)  # a valid TOML basic string
    if isinstance(v, (list, tuple)):
        if v and isinstance(v[0], (list, tuple)):
            return "[\n" + "".join(f"  {_toml_value(r)},\n" for r in v) + "]"
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(prefix: str, tbl: dict, lines: list[str], array: bool = False) -> None:
    lines.append(f"[[{prefix}]]" if array else f"[{prefix}]")
    subs = []
    for k, v in tbl.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    lines.append("")
    for k, v in subs:
        _toml_table(f"{prefix}.{k}", v, lines)


def dumps_gainset(doc: dict) -> str:
    """TOML text of a gain-set document (``meta``, ``design``, ``entry`` list, ``hash``).

    Parameters
    ----------
    doc : dict
        The document, ``hash`` included.

    Returns
    -------
    str
        The file's text, with the header comment saying it is never edited.
    """
    lines = [
        f"# Gain set {doc['meta']['name']!s}: written by `aeroctl design`; never edit it (the content hash",
        "# below covers every value): a change is a new file. See gains/README.md.",
        "",
    ]
    for key in ("meta", "design"):
        _toml_table(key, doc[key], lines)
    for e in doc["entry"]:
        _toml_table("entry", e, lines, array=True)
    _toml_table("hash", doc["hash"], lines)
    return "\n".join(lines)


def write_gainset(doc: dict, path: str | Path, force: bool = False, verify: bool = True) -> Path:
    """Hash, render and write a gain-set document atomically (temp file + rename).

    Refuses to replace an existing file unless ``force``: a gain set is never edited in place.
    The text is parsed back, and with ``verify`` checked like :func:`load_gainset` does
    (:func:`aeroctl.setcheck.verify_gainset`), before anything is written: a file the loader
    would refuse is never written.

    Parameters
    ----------
    doc : dict
        The document without its ``[hash]`` table (:func:`aeroctl.design.design_gainset`).
    path : str or Path
        The file to write; its folder must exist.
    force : bool
        Replace an existing file.
    verify : bool
        Check stability from the matrices before writing; ``False`` is for a document still
        being analysed (its intervals not yet clipped to where it holds).

    Returns
    -------
    Path
        The file written.
    """
    p = Path(path)
    if p.exists() and not force:
        raise UserError(f"{p}: already exists; a gain set is never edited in place (choose a new name, or --force)")
    if not p.parent.is_dir():
        raise UserError(f"{p}: folder {p.parent} does not exist")
    doc = dict(doc)
    doc["hash"] = {"content_sha256": content_hash(doc)}
    text = dumps_gainset(doc)
    gs = parse_gainset(text, str(p))  # never write a file the loader would refuse
    if verify:
        from .setcheck import verify_gainset

        verify_gainset(gs)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return p


# ---------------------------------------------------------------------------------------------
# Loading and validation


def _fail(src: str, msg: str):
    raise UserError(f"gain set {src}: {msg}")


def _num(src, where, v, kind=float):
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            _fail(src, f"{where} must be an integer, got {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(src, f"{where} must be a number, got {v!r}")
    if not math.isfinite(v):
        _fail(src, f"{where} must be finite, got {v!r}")
    return float(v)


def _vector(src, where, v, n, kind=float):
    if not isinstance(v, list) or len(v) != n:
        size = len(v) if isinstance(v, list) else type(v).__name__
        _fail(src, f"{where} must have {n} entries, got {size}")
    return tuple(_num(src, f"{where}[{i}]", x, kind) for i, x in enumerate(v))


def _matrix(src, where, v, rows, cols, kind=float):
    if not isinstance(v, list) or len(v) != rows:
        size = len(v) if isinstance(v, list) else type(v).__name__
        _fail(src, f"{where} must have {rows} rows, got {size}")
    return tuple(_vector(src, f"{where}[{i}]", r, cols, kind) for i, r in enumerate(v))


def _table(src, doc, key):
    t = doc.get(key)
    if not isinstance(t, dict):
        _fail(src, f"missing table [{key}]")
    return t


def _get(src, tbl, key, where):
    if key not in tbl:
        _fail(src, f"missing key {where}.{key}")
    return tbl[key]


F32_MAX = 3.4028234663852886e38


def _first_nonfinite(obj, where="", limit=None):
    """Where the first NaN/inf (or, with ``limit``, number beyond it) in a parsed document is ("" if none)."""
    if isinstance(obj, (int, float)) and not isinstance(obj, bool) and limit is not None:
        try:
            return "" if abs(float(obj)) <= limit else (where or "a value")
        except OverflowError:
            return where or "a value"
    if isinstance(obj, float):
        return "" if math.isfinite(obj) else (where or "a value")
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, list):
        items = ((f"[{i}]", v) for i, v in enumerate(obj))
    else:
        return ""
    for k, v in items:
        sub = f"{where}{k}" if str(k).startswith("[") else (f"{where}.{k}" if where else str(k))
        hit = _first_nonfinite(v, sub, limit)
        if hit:
            return hit
    return ""


def parse_gainset(text: str, source: str = "<text>") -> GainSet:
    """Parse and validate gain-set text; raise :class:`UserError` saying what is wrong.

    Parameters
    ----------
    text : str
        A gain-set file's TOML text.
    source : str
        Where the text came from; every error names it, and it is kept as
        :attr:`GainSet.source`.

    Returns
    -------
    GainSet
        The validated set (the checks of :func:`load_gainset`).
    """
    src = source
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        _fail(src, f"not valid TOML (truncated or damaged?): {exc}")
    except RecursionError:
        _fail(src, "not valid TOML: nested too deeply")
    for key in doc:
        if key not in ("meta", "design", "entry", "hash"):
            _fail(src, f"unknown table [{key}]")
    meta = _table(src, doc, "meta")
    design = _table(src, doc, "design")
    htab = _table(src, doc, "hash")
    fmt = _get(src, meta, "format", "[meta]")
    if fmt != FORMAT:
        _fail(src, f"[meta] format must be {FORMAT!r}, got {fmt!r}")
    bad = _first_nonfinite(doc)
    if bad:
        _fail(src, f"{bad} must be finite, got a NaN or infinity")
    big = _first_nonfinite(doc, limit=F32_MAX)
    if big:
        _fail(src, f"{big} does not fit a float32 (|x| > {F32_MAX:.3g})")
    want = _get(src, htab, "content_sha256", "[hash]")
    got = content_hash(doc)
    if want != got:
        _fail(
            src,
            f"content hash mismatch (file edited or damaged after design): "
            f"[hash] content_sha256 = {str(want)[:16]}..., content hashes to {got[:16]}...",
        )

    name = _get(src, meta, "name", "[meta]")
    if not isinstance(name, str) or not NAME_RE.match(name):
        _fail(src, f"[meta] name must be 1-31 characters [A-Za-z0-9._-], got {name!r}")
    for key in ("model_file", "model_sha256", "model_name"):
        if not isinstance(_get(src, meta, key, "[meta]"), str):
            _fail(src, f"[meta] {key} must be a string")
    if not re.fullmatch(r"[0-9a-f]{64}", meta["model_sha256"]):
        _fail(src, "[meta] model_sha256 must be 64 hex digits")
    tick = _num(src, "[meta] tick_hz", _get(src, meta, "tick_hz", "[meta]"))
    if not 1.0 <= tick <= 100_000.0:
        _fail(src, f"[meta] tick_hz must be in [1, 100000], got {tick}")
    n = _num(src, "[meta] n_states", _get(src, meta, "n_states", "[meta]"), int)
    if n not in STATE_NAMES:
        _fail(src, f"[meta] n_states must be 12 or 8 (the state contract), got {n}")
    names = _get(src, meta, "state_names", "[meta]")
    if tuple(names) != STATE_NAMES[n]:
        _fail(src, f"[meta] state_names must be the {n}-state contract {list(STATE_NAMES[n])}, got {names}")
    if tuple(_get(src, meta, "output_names", "[meta]")) != OUTPUT_NAMES:
        _fail(src, f"[meta] output_names must be {list(OUTPUT_NAMES)}")
    if tuple(_get(src, meta, "input_names", "[meta]")) != INPUT_NAMES:
        _fail(src, f"[meta] input_names must be {list(INPUT_NAMES)}")
    conv = _get(src, meta, "conventions", "[meta]")
    if conv != CONVENTIONS:
        _fail(src, f"[meta] conventions must be exactly {CONVENTIONS}, got {conv}")
    for key in ("Q_diag", "W_diag"):
        _vector(src, f"[design] {key}", _get(src, design, key, "[design]"), n)
    _vector(src, "[design] RN_diag", _get(src, design, "RN_diag", "[design]"), 2)
    _num(src, "[design] R", _get(src, design, "R", "[design]"))
    _num(src, "[design] max_margin_loss", _get(src, design, "max_margin_loss", "[design]"))

    raw_entries = doc.get("entry")
    if not isinstance(raw_entries, list) or not raw_entries:
        _fail(src, "missing [[entry]] tables (a gain set needs at least one)")
    if len(raw_entries) > MAX_FILE_ENTRIES:
        _fail(src, f"{len(raw_entries)} entries, more than {MAX_FILE_ENTRIES}")
    entries = []
    for k, e in enumerate(raw_entries):
        entries.append(_parse_entry(src, f"[[entry]] {k}", e, n, tick))
    for k in range(1, len(entries)):
        if entries[k].airspeed_lo_mps < entries[k - 1].airspeed_hi_mps:
            _fail(
                src,
                f"[[entry]] {k}: interval starts at {entries[k].airspeed_lo_mps} m/s, "
                f"before entry {k - 1} ends ({entries[k - 1].airspeed_hi_mps} m/s): "
                "entries must be ordered and non-overlapping",
            )
    return GainSet(
        name=name,
        meta=meta,
        design=design,
        entries=tuple(entries),
        content_sha256=got,
        file_sha256=hashlib.sha256(text.encode()).hexdigest(),
        source=source,
    )


ENTRY_KEYS = (
    "design_airspeed_mps",
    "airspeed_lo_mps",
    "airspeed_hi_mps",
    "Phi",
    "Gamma",
    "L",
    "C",
    "K",
    "q",
    "quantised",
    "checks",
)


def _parse_entry(src, where, e, n, tick) -> GainEntry:
    if not isinstance(e, dict):
        _fail(src, f"{where} must be a table")
    unknown = sorted(set(e) - set(ENTRY_KEYS))
    if unknown:
        _fail(src, f"{where}: unknown key {unknown[0]!r} (an [[entry]] has only {', '.join(ENTRY_KEYS)})")
    U = _num(src, f"{where} design_airspeed_mps", _get(src, e, "design_airspeed_mps", where))
    lo = _num(src, f"{where} airspeed_lo_mps", _get(src, e, "airspeed_lo_mps", where))
    hi = _num(src, f"{where} airspeed_hi_mps", _get(src, e, "airspeed_hi_mps", where))
    if not 0 <= lo < hi:
        _fail(src, f"{where}: interval must satisfy 0 <= lo < hi, got [{lo}, {hi})")
    if not lo <= U <= hi:
        _fail(src, f"{where}: design airspeed {U} m/s outside its interval [{lo}, {hi})")
    Phi = _matrix(src, f"{where} Phi", _get(src, e, "Phi", where), n, n)
    Gamma = _vector(src, f"{where} Gamma", _get(src, e, "Gamma", where), n)
    L = _matrix(src, f"{where} L", _get(src, e, "L", where), n, 2)
    C = _matrix(src, f"{where} C", _get(src, e, "C", where), 2, n)
    K = _vector(src, f"{where} K", _get(src, e, "K", where), n)
    sel = tuple(tuple(1.0 if j == m else 0.0 for j in range(n)) for m in range(2))
    if C != sel:
        _fail(src, f"{where} C must select y = [h, alpha] (states 0 and 1), got {C}")
    qt = _get(src, e, "q", where)
    if not isinstance(qt, dict) or set(qt) != set(QKEYS):
        _fail(src, f"{where} q must have exactly the keys {list(QKEYS)}")
    q = {}
    for key in QKEYS:
        q[key] = _num(src, f"{where} q.{key}", qt[key], int)
        if not 0 <= q[key] <= 31:
            _fail(src, f"{where} q.{key} must be 0..31 fractional bits, got {q[key]}")
    qt = _get(src, e, "quantised", where)
    if not isinstance(qt, dict):
        _fail(src, f"{where} quantised must be a table")
    shapes = {
        "Phi": (Phi, "phi", (n, n)),
        "Gamma": (Gamma, "gamma", (n,)),
        "L": (L, "l", (n, 2)),
        "C": (C, "c", (2, n)),
        "K": (K, "k", (n,)),
    }
    quant = {}
    for key, (mat, fk, shape) in shapes.items():
        raw = _get(src, qt, key, f"{where} quantised")
        w = f"{where} quantised.{key}"
        got = _matrix(src, w, raw, *shape, kind=int) if len(shape) == 2 else _vector(src, w, raw, shape[0], kind=int)
        want = _map(mat, lambda v, f=q[fk]: quantize(v, f))
        if got != want:
            _fail(src, f"{w} is not round({key} * 2^{q[fk]}) of the float matrix")
        flat = [v for r in got for v in r] if len(shape) == 2 else list(got)
        if any(v in (INT32_MIN, INT32_MAX) for v in flat):
            _fail(src, f"{w} saturates int32: Q{q[fk]} is too fine for {key}")
        quant[key] = got
    checks = _get(src, e, "checks", where)
    if not isinstance(checks, dict):
        _fail(src, f"{where} checks must be a table")
    for key in ("loop_spectral_radius_float", "loop_spectral_radius_quantised", "margin_loss", "observer_speed_ratio"):
        _num(src, f"{where} checks.{key}", _get(src, checks, key, f"{where} checks"))
    if not checks["loop_spectral_radius_quantised"] < 1.0:
        _fail(
            src,
            f"{where}: the quantised closed loop is not stable "
            f"(spectral radius {checks['loop_spectral_radius_quantised']})",
        )
    return GainEntry(
        design_airspeed_mps=U,
        airspeed_lo_mps=lo,
        airspeed_hi_mps=hi,
        Phi=Phi,
        Gamma=Gamma,
        L=L,
        C=C,
        K=K,
        q=q,
        quantised=quant,
        checks=checks,
        tick_hz=tick,
    )


MAX_FILE_BYTES = 4 << 20


def load_gainset(path: str | Path, verify: bool = True) -> GainSet:
    """Read and validate a gain-set file; raise :class:`UserError` saying what is wrong.

    Checks: TOML well-formed, every key present and no unknown key, the content hash, the state
    contract and dimensions, finite numbers, the C matrix and the stated conventions, quantised
    copies equal to ``round(X * 2^f)`` without saturation, and ordered non-overlapping
    intervals.

    Parameters
    ----------
    path : str or Path
        The gain-set file (``gains/sets/NAME.toml``).
    verify : bool
        Also recompute stability from the matrices and the rig model over every stated interval
        (:func:`aeroctl.setcheck.verify_gainset`: the file's ``checks`` numbers are not
        trusted); that needs numpy, so ``aeroctl.codegen`` passes ``False``.

    Returns
    -------
    GainSet
        The set, with its content and file hashes and its source path.
    """
    gs = parse_gainset(read_text_file(path, "gain set"), str(Path(path)))
    if verify:
        from .setcheck import verify_gainset

        verify_gainset(gs)
    return gs
