"""Helpers to build LCM messages correctly: fully sized fixed arrays, NUL-padded names, the
gain-entry digest, commands.

The generated Python classes default ``byte[N]`` fields to ``b""``, which would encode short;
always start from :func:`new_message`.
"""

from __future__ import annotations

import hashlib
import struct
import time

from ..errors import UserError
from .lcmgen import import_msgs

NAME_BYTES = 32
HASH_BYTES = 32
MAX_STATES = 16

# Digest layout (protocol/framing.md, "Gain-entry digest"): little-endian, no padding.
_DIGEST_HEAD = struct.Struct("<32shhb4f5b")


def wire_names(type_name: str, prefix: str) -> dict[int, str]:
    """The wire enum ``prefix*`` of an LCM type as ``{value: name}``.

    Every wire enum (ops, states, trip reasons, refusals, error bit positions) is an LCM
    constant in ``protocol/*.lcm``; the firmware static-asserts its C enums against the same
    constants, so this is the one place the ground station learns them. A ``*_COUNT``
    sentinel is not a member.

    Parameters
    ----------
    type_name : str
        The LCM type, e.g. ``"status_t"``.
    prefix : str
        The enum's constant prefix, e.g. ``"TRIP_"``.

    Returns
    -------
    dict of int to str
        Value to name, names in lower case without the prefix
        (``wire_names("status_t", "TRIP_")[1] == "stall"``).
    """
    cls = getattr(import_msgs(), type_name, None)
    if cls is None:
        raise UserError(f"unknown LCM type {type_name!r}")
    return {
        getattr(cls, k): k[len(prefix) :].lower()
        for k in dir(cls)
        if k.startswith(prefix) and not k.endswith("_COUNT") and isinstance(getattr(cls, k), int)
    }


def wire_const(type_name: str, name: str) -> int:
    """One LCM constant of a type (``wire_const("command_t", "OP_ARM") == 1``).

    Parameters
    ----------
    type_name : str
        The LCM type, e.g. ``"command_t"``.
    name : str
        The constant's name.

    Returns
    -------
    int
        Its value; a :class:`UserError` when the type has no such constant.
    """
    cls = getattr(import_msgs(), type_name, None)
    value = getattr(cls, name, None)
    if not isinstance(value, int):
        raise UserError(f"LCM type {type_name!r} has no constant {name!r}")
    return value


def new_message(type_name: str):
    """A message of ``aeroctl_msgs.<type_name>`` with every fixed array at its full size.

    Parameters
    ----------
    type_name : str
        The LCM type, e.g. ``"command_t"``.

    Returns
    -------
    LCM message
        A new message, numbers 0, byte arrays zero-filled.
    """
    cls = getattr(import_msgs(), type_name, None)
    if cls is None:
        raise UserError(f"unknown LCM type {type_name!r}")
    msg = cls()
    for field, typ, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if dims is None:
            continue
        if len(dims) != 1 or not isinstance(dims[0], int):
            raise UserError(f"{type_name}.{field}: only fixed 1-D arrays are supported")
        n = dims[0]
        setattr(msg, field, bytes(n) if typ == "byte" else [0.0 if typ in ("float", "double") else 0] * n)
    return msg


def pack_name(text: str, size: int = NAME_BYTES) -> bytes:
    """UTF-8 text NUL-padded to ``size`` bytes (at least one NUL kept at the end).

    Parameters
    ----------
    text : str
        The name (e.g. a gain set's).
    size : int
        The field's size in bytes.

    Returns
    -------
    bytes
        ``size`` bytes; a :class:`UserError` when the text does not fit.
    """
    raw = text.encode("utf-8")
    if len(raw) >= size:
        raise UserError(f"name {text!r} is {len(raw)} bytes; at most {size - 1} fit")
    return raw + bytes(size - len(raw))


def unpack_name(raw: bytes) -> str:
    """Inverse of :func:`pack_name`: the text up to the first NUL.

    Parameters
    ----------
    raw : bytes
        The NUL-padded field from a message.

    Returns
    -------
    str
        The name (undecodable bytes replaced).
    """
    return bytes(raw).split(b"\0", 1)[0].decode("utf-8", errors="replace")


def gain_entry_digest(msg) -> bytes:
    """SHA-256 over the numeric content of a ``gain_entry_t`` in the documented layout.

    Layout (little-endian, no padding): ``set_hash[32] | entry_index i16 | entry_count i16 |
    n_states i8 | airspeed_lo_m_s, airspeed_hi_m_s, design_airspeed_m_s, tick_rate_hz f32 |
    phi, gamma, l, c, k frac_bits i8 | Phi[256] | Gamma[16] | L[32] | C[32] | K[16]`` (f32).
    ``utime``, ``seq``, ``set_name`` and ``digest`` itself are not covered.

    Parameters
    ----------
    msg : gain_entry_t
        The entry.

    Returns
    -------
    bytes
        The 32-byte digest the firmware recomputes before it stages the entry.
    """
    if len(msg.set_hash) != HASH_BYTES:
        raise UserError("gain entry: set_hash must be 32 bytes")
    head = _DIGEST_HEAD.pack(
        bytes(msg.set_hash),
        msg.entry_index,
        msg.entry_count,
        msg.n_states,
        msg.airspeed_lo_m_s,
        msg.airspeed_hi_m_s,
        msg.design_airspeed_m_s,
        msg.tick_rate_hz,
        msg.phi_frac_bits,
        msg.gamma_frac_bits,
        msg.l_frac_bits,
        msg.c_frac_bits,
        msg.k_frac_bits,
    )
    h = hashlib.sha256(head)
    for name, n in (("Phi", 256), ("Gamma", 16), ("L", 32), ("C", 32), ("K", 16)):
        values = getattr(msg, name)
        if len(values) != n:
            raise UserError(f"gain entry: {name} must have {n} values, got {len(values)}")
        h.update(struct.pack(f"<{n}f", *values))
    return h.digest()


def make_gain_entry(
    *,
    set_hash: bytes,
    set_name: str,
    entry_index: int,
    entry_count: int,
    n_states: int,
    airspeed_lo_m_s: float,
    airspeed_hi_m_s: float,
    design_airspeed_m_s: float,
    tick_rate_hz: float,
    Phi,
    Gamma,
    L,
    C,
    K,
    frac_bits=(0, 0, 0, 0, 0),
    seq: int = 0,
    utime: int | None = None,
):
    """A ``gain_entry_t`` from matrices of the used size (n x n, n, n x 2, 2 x n, n).

    The matrices are zero-padded into the 16-state arrays row-major and the digest is set.

    Parameters
    ----------
    set_hash : bytes
        The set's 32-byte hash (every entry of a set carries it).
    set_name : str
        The set's name (at most 31 bytes of UTF-8).
    entry_index, entry_count : int
        This entry's index and the set's number of entries.
    n_states : int
        States of the observer, 1..16.
    airspeed_lo_m_s, airspeed_hi_m_s : float
        The airspeed interval the entry covers [m/s], lower end included.
    design_airspeed_m_s : float
        The airspeed it was designed at [m/s].
    tick_rate_hz : float
        The controller tick it was discretised at [Hz].
    Phi, Gamma, L, C, K : array_like
        The observer and regulator matrices, n x n, n, n x 2, 2 x n and n.
    frac_bits : tuple of int
        Fractional bits of Phi, Gamma, L, C and K in the fixed-point build.
    seq : int
        The message's sequence number.
    utime : int or None
        Its time stamp [us] (default: now).

    Returns
    -------
    gain_entry_t
        The message, digest set; a :class:`UserError` on a wrong size.
    """
    if not 1 <= n_states <= MAX_STATES:
        raise UserError(f"gain entry: n_states must be 1..{MAX_STATES}, got {n_states}")
    if len(set_hash) != HASH_BYTES:
        raise UserError("gain entry: set_hash must be 32 bytes")
    msg = new_message("gain_entry_t")
    msg.utime = int(time.time() * 1e6) if utime is None else int(utime)
    msg.seq = seq
    msg.set_hash = bytes(set_hash)
    msg.set_name = pack_name(set_name)
    msg.entry_index, msg.entry_count, msg.n_states = entry_index, entry_count, n_states
    msg.airspeed_lo_m_s, msg.airspeed_hi_m_s = airspeed_lo_m_s, airspeed_hi_m_s
    msg.design_airspeed_m_s, msg.tick_rate_hz = design_airspeed_m_s, tick_rate_hz
    (msg.phi_frac_bits, msg.gamma_frac_bits, msg.l_frac_bits, msg.c_frac_bits, msg.k_frac_bits) = frac_bits

    n = n_states
    msg.Phi = _embed(Phi, n, n, MAX_STATES, MAX_STATES, "Phi")
    msg.Gamma = _embed([[g] for g in Gamma], n, 1, MAX_STATES, 1, "Gamma")
    msg.L = _embed(L, n, 2, MAX_STATES, 2, "L")
    msg.C = _embed(C, 2, n, 2, MAX_STATES, "C")
    msg.K = _embed([list(K)], 1, n, 1, MAX_STATES, "K")
    msg.digest = gain_entry_digest(msg)
    return msg


def _embed(M, rows: int, cols: int, R: int, Cn: int, name: str) -> list[float]:
    """Row-major R x Cn zero-padded copy of the rows x cols matrix M (list of rows)."""
    M = [list(r) for r in M]
    if len(M) != rows or any(len(r) != cols for r in M):
        raise UserError(f"gain entry: {name} must be {rows}x{cols}")
    out = [0.0] * (R * Cn)
    for i, r in enumerate(M):
        for j, v in enumerate(r):
            out[i * Cn + j] = float(v)
    return out


def make_command(op: int, seq: int, utime: int | None = None, **fields):
    """A ``command_t`` with ``op`` and the given fields (others 0).

    Parameters
    ----------
    op : int
        The op code (``wire_const("command_t", "OP_...")``).
    seq : int
        The command's sequence number (its ack echoes it).
    utime : int or None
        Its time stamp [us] (default: now).
    **fields
        Other ``command_t`` fields by name (e.g. ``airspeed_m_s``).

    Returns
    -------
    command_t
        The message; a :class:`UserError` for a field the type does not have.
    """
    msg = new_message("command_t")
    msg.utime = int(time.time() * 1e6) if utime is None else int(utime)
    msg.seq, msg.op = seq, op
    for k, v in fields.items():
        if k not in type(msg).__slots__:
            raise UserError(f"command_t has no field {k!r}")
        setattr(msg, k, v)
    return msg
