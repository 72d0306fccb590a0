"""The run file: the compact fixed-record binary that the host-in-the-loop runner writes.

Layout (little-endian)::

    b"AERORUN1"                     8 bytes, magic and format version
    uint32 header_len               length of the JSON header that follows
    header (UTF-8 JSON)             {"columns": [[name, dtype], ...], "meta": {...}}
    records                         one packed record per control tick, fields in column order

``dtype`` is a numpy type code without byte order (``f8``, ``f4``, ``i4``, ``u4``, ``u2``,
``u1``, ``i8``). The record count is not in the header, so a writer can stream and a run cut
short by a crash stays readable: the reader drops a trailing partial record. Columns come back
as numpy arrays by name (a structured-array view, no copy).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError

MAGIC = b"AERORUN1"
_DTYPES = {"f8", "f4", "i4", "u4", "u2", "u1", "i8", "i2", "i1"}


@dataclass
class Run:
    """A recorded run: ``cols[name]`` is a numpy array with one value per tick."""

    path: Path
    meta: dict
    records: np.ndarray

    @property
    def cols(self):
        return self.records

    def __len__(self) -> int:
        return len(self.records)

    def has(self, name: str) -> bool:
        return name in (self.records.dtype.names or ())

    def __getitem__(self, name: str) -> np.ndarray:
        if not self.has(name):
            raise UserError(f"run file {self.path}: no column {name!r}")
        return self.records[name]


def read_run(path: str | Path) -> Run:
    """Read a run file; a missing, foreign or damaged file gives a :class:`UserError`.

    Parameters
    ----------
    path : str or Path
        The file (``run.bin`` as the runner writes it).

    Returns
    -------
    Run
        Its columns (by name) and its metadata (``meta``).
    """
    p = Path(path)
    if p.is_dir():
        p = p / "run.bin"
    from .fileio import read_bytes_file

    data = read_bytes_file(p, "run file")
    if len(data) < 12 or data[:8] != MAGIC:
        raise UserError(f"run file {p}: not an aeroctl run file (bad magic)")
    (hlen,) = struct.unpack_from("<I", data, 8)
    if 12 + hlen > len(data):
        raise UserError(f"run file {p}: truncated header")
    try:
        header = json.loads(data[12 : 12 + hlen].decode())
        cols = [(str(n), str(t)) for n, t in header["columns"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"run file {p}: bad header: {exc}") from None
    for n, t in cols:
        if t not in _DTYPES:
            raise UserError(f"run file {p}: column {n!r} has unknown dtype {t!r}")
    dt = np.dtype([(n, "<" + t) for n, t in cols])
    body = memoryview(data)[12 + hlen :]
    nrec = len(body) // dt.itemsize if dt.itemsize else 0
    rec = np.frombuffer(body[: nrec * dt.itemsize], dtype=dt)
    return Run(path=p, meta=header.get("meta", {}), records=rec)


def write_run(path: str | Path, columns: dict[str, np.ndarray], meta: dict | None = None) -> Path:
    """Write columns as a run file (used by Python-side tools and tests), atomically.

    Parameters
    ----------
    path : str or Path
        Where to write.
    columns : dict of str to numpy.ndarray
        Equal-length columns; ``t_s`` is the time [s].
    meta : dict or None
        JSON-serialisable metadata kept in the file.

    Returns
    -------
    Path
        ``path``.
    """
    p = Path(path)
    names = list(columns)
    arrays = [np.asarray(columns[n]) for n in names]
    n = len(arrays[0]) if arrays else 0
    if any(len(a) != n for a in arrays):
        raise ValueError("all columns must have the same length")
    dt = np.dtype([(nm, "<" + a.dtype.kind + str(a.dtype.itemsize)) for nm, a in zip(names, arrays)])
    rec = np.empty(n, dtype=dt)
    for nm, a in zip(names, arrays):
        rec[nm] = a
    header = json.dumps({"columns": [[nm, dt[nm].str[1:]] for nm in names], "meta": meta or {}}).encode()
    tmp = p.with_suffix(p.suffix + ".tmp")
    with open(tmp, "wb") as f:
        f.write(MAGIC + struct.pack("<I", len(header)) + header)
        f.write(rec.tobytes())
    tmp.replace(p)
    return p
