"""Reading the files users give: one place that refuses what is not a
regular file of sane size (a folder, /dev/zero, a fifo: read_text() on /dev/zero never ends),
is not UTF-8, or is TOML nested so deeply that the parser recurses out, each with one
:class:`UserError` line naming the file. Standard library only (codegen imports it)."""

from __future__ import annotations

import stat
import tomllib
from pathlib import Path

from .errors import UserError

MAX_TEXT_BYTES = 4 << 20  # every text input of the tools is far smaller
MAX_BINARY_BYTES = 1 << 30  # run files


def read_bytes_file(path, what: str, max_bytes: int = MAX_BINARY_BYTES) -> bytes:
    """The bytes of a regular file, or one :class:`UserError` line saying why not.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, for the message (``"gain set"``, ``"key file"``).
    max_bytes : int
        Larger files are refused without being read.

    Returns
    -------
    bytes
        The file's content.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise UserError(f"{what} {p}: no such file") from None
    except OSError as exc:
        raise UserError(f"{what} {p}: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise UserError(f"{what} {p}: is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"{what} {p}: not a regular file (a device or a pipe?)")
    if st.st_size > max_bytes:
        raise UserError(f"{what} {p}: {st.st_size} bytes, more than any {what} ({max_bytes} bytes)")
    try:
        return p.read_bytes()
    except OSError as exc:
        raise UserError(f"{what} {p}: cannot read: {exc.strerror}") from None


def read_text_file(path, what: str, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file (:func:`read_bytes_file`, then decoded).

    Parameters
    ----------
    path : str or os.PathLike
        The text file (a model, gain set, policy, weights or scenario file).
    what : str
        Its kind as the error line names it, e.g. ``"model file"``.
    max_bytes : int
        Larger files are refused without being read.

    Returns
    -------
    str
        The file's text.
    """
    data = read_bytes_file(path, what, max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{what} {Path(path)}: not UTF-8 text (a binary file?)") from None


def parse_toml(text: str, where: str) -> dict:
    """``tomllib.loads`` with its errors as one line.

    Parameters
    ----------
    text : str
        The TOML text.
    where : str
        Names the file in the message.

    Returns
    -------
    dict
        The parsed document.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise UserError(f"{where}: not valid TOML: nested too deeply") from None


def load_toml_file(path, what: str) -> dict:
    """A TOML file read with :func:`read_text_file` and parsed with :func:`parse_toml`.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, for the message.

    Returns
    -------
    dict
        The parsed document.
    """
    return parse_toml(read_text_file(path, what), f"{what} {Path(path)}")
