"""Command authentication: the per-rig key, the strictly increasing counter, the tag.

A signed frame carries ``counter (u64 LE) | tag (8 bytes)`` after the LCM payload, where
``tag = HMAC-SHA256(key, channel_id | lcm_bytes | counter)[:8]`` (protocol/framing.md).
The ground-station key lives in a key file (``--key-file`` or ``AEROCTL_KEY_FILE``): one line
of 64 hex digits, made by :func:`generate_key_file`. No key is ever committed.
"""

from __future__ import annotations

import hmac
import hashlib
import os
import secrets
import time
from pathlib import Path

from ..errors import UserError
from .channels import FRAME

KEY_BYTES = FRAME["key_bytes"]
COUNTER_BYTES = FRAME["counter_bytes"]
TAG_BYTES = FRAME["tag_bytes"]
AUTH_BYTES = COUNTER_BYTES + TAG_BYTES
KEY_ENV = "AEROCTL_KEY_FILE"
# A counter is ``sender << SENDER_SHIFT | time``: the top byte names the sender (a clock), the
# low 56 bits are its signing time in microseconds; the firmware keeps one replay window per
# sender (protocol/c/proto_frame.h), so one clock never refuses another's frames. Ids 0..14
# (the firmware's replay store keeps its boot counter under 15).
SENDERS = 15
SENDER_SHIFT = 56
TIME_MASK = (1 << SENDER_SHIFT) - 1
SENDER_ENV = "AEROCTL_SENDER_ID"
TOOLS_SENDER = 0  # the tools of the ground-station PC (its clock)
BRIDGE_SENDER = 1  # the bridge's heartbeats


def counter_sender(counter: int) -> int:
    """The sender id of a signing counter (its top byte).

    Parameters
    ----------
    counter : int
        A signed frame's counter.

    Returns
    -------
    int
        The sender id.
    """
    return counter >> SENDER_SHIFT


def counter_time(counter: int) -> int:
    """The signing time [us] of a counter (its low 56 bits).

    Parameters
    ----------
    counter : int
        A signed frame's counter.

    Returns
    -------
    int
        Microseconds on the sender's clock.
    """
    return counter & TIME_MASK


def sender_from_env() -> int:
    """The tools' sender id: ``$AEROCTL_SENDER_ID`` (0 and 2..14), else 0.

    A tool on another PC, or with a clock of its own, takes an id of its own so that its clock
    never refuses (or is refused because of) the other tools' requests.

    Returns
    -------
    int
        The sender id; a :class:`UserError` when the variable is not such a number.
    """
    text = os.environ.get(SENDER_ENV, "").strip()
    if not text:
        return TOOLS_SENDER
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v < SENDERS or v == BRIDGE_SENDER:
        raise UserError(
            f"{SENDER_ENV}={text!r}: a sender id is 0 or 2..{SENDERS - 1} ({BRIDGE_SENDER} is the bridge's)"
        )
    return v


def parse_key(text: str, where: str = "key") -> bytes:
    """32 key bytes from 64 hex digits; blank lines and ``#`` comment lines are ignored.

    Parameters
    ----------
    text : str
        A key file's text.
    where : str
        What the errors name (``"key file PATH"``).

    Returns
    -------
    bytes
        The key; a :class:`UserError` when it is not 64 hex digits.
    """
    lines = [ln.strip() for ln in text.splitlines()]
    digits = "".join(ln for ln in lines if ln and not ln.startswith("#"))
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        raise UserError(f"{where}: not hex digits") from None
    if len(key) != KEY_BYTES:
        raise UserError(f"{where}: need {2 * KEY_BYTES} hex digits ({KEY_BYTES} bytes), got {len(digits)}")
    return key


def load_key(path: str | os.PathLike | None = None) -> bytes:
    """The rig key from ``path``, else from the file named by ``$AEROCTL_KEY_FILE``.

    Parameters
    ----------
    path : str or os.PathLike or None
        The key file (``--key-file``); None: ``$AEROCTL_KEY_FILE``.

    Returns
    -------
    bytes
        The 32-byte key; a one-line :class:`UserError` when there is none or it cannot be read.
    """
    if path is None:
        path = os.environ.get(KEY_ENV)
        if not path:
            raise UserError(f"no rig key: pass --key-file or set {KEY_ENV} (make one with: aeroctl keygen --out FILE)")
    p = Path(path)
    try:
        if not p.is_file():  # a folder, /dev/zero, a fifo: never read it
            raise UserError(f"key file {p} not found" if not p.exists() else f"key file {p}: not a regular file")
        if p.stat().st_size > 4096:
            raise UserError(f"key file {p}: {p.stat().st_size} bytes, not a key file (a key is 64 hex digits)")
        raw = p.read_bytes()
        mode = p.stat().st_mode
    except OSError as exc:
        raise UserError(f"key file {p}: {exc.strerror}") from None
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise UserError(f"key file {p}: binary data, not hex digits") from None
    key = parse_key(text, f"key file {p}")
    if mode & 0o077:
        raise UserError(f"key file {p} is readable or writable by others (mode {mode & 0o777:04o}): run chmod 600 {p}")
    return key


def generate_key_file(path: str | os.PathLike) -> bytes:
    """Write a fresh random key to ``path`` (mode 0600, never overwrites).

    Parameters
    ----------
    path : str or os.PathLike
        The new key file.

    Returns
    -------
    bytes
        The key written.
    """
    p = Path(path)
    key = secrets.token_bytes(KEY_BYTES)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise UserError(f"key file {p} exists; refusing to overwrite") from None
    with os.fdopen(fd, "w") as f:
        f.write("# aeroctl rig key: keep secret, never commit\n" + key.hex() + "\n")
    return key


def compute_tag(key: bytes, signed_part: bytes) -> bytes:
    """Truncated HMAC-SHA256 over ``channel_id | lcm | counter``.

    Parameters
    ----------
    key : bytes
        The rig key.
    signed_part : bytes
        The frame's id, message and counter.

    Returns
    -------
    bytes
        The first :data:`TAG_BYTES` bytes of the HMAC.
    """
    return hmac.new(key, signed_part, hashlib.sha256).digest()[:TAG_BYTES]


def render_key_header(key: bytes) -> str:
    """C header text with the key as an initialiser, for a firmware build input under build/.

    Parameters
    ----------
    key : bytes
        The 32-byte rig key to embed.

    Returns
    -------
    str
        The header (``AEROCTL_RIG_KEY_INIT``); it holds the key, so it is never committed.
    """
    body = ", ".join(f"0x{b:02x}" for b in key)
    return (
        "/* Generated rig key: a build input, never committed. */\n"
        "#ifndef AEROCTL_RIG_KEY_H\n#define AEROCTL_RIG_KEY_H\n"
        f"#define AEROCTL_RIG_KEY_INIT {{ {body} }}\n#endif\n"
    )


class Signer:
    """Signs frames with a key and a strictly increasing counter.

    The counter is ``sender << SENDER_SHIFT | t`` where t is the larger of (last t + 1) and
    the wall-clock time in microseconds since the Unix epoch, so it keeps increasing across
    ground-station restarts without a stored state (the idea of MAVLink 2's signing timestamp,
    with its link id as the sender). ``sender`` defaults to :func:`sender_from_env` (0 when
    ``start`` is given); ``start`` fixes the first counter (tests).
    """

    def __init__(self, key: bytes, start: int | None = None, sender: int | None = None):
        if len(key) != KEY_BYTES:
            raise UserError(f"rig key must be {KEY_BYTES} bytes")
        self.key = bytes(key)
        if sender is None:
            sender = TOOLS_SENDER if start is not None else sender_from_env()
        if not 0 <= sender < SENDERS:
            raise UserError(f"sender id must be in 0..{SENDERS - 1}, got {sender}")
        self.sender = sender
        self._last = -1 if start is None else start - 1
        self._clock = start is None

    def next_counter(self) -> int:
        """The next counter (strictly larger than the previous one).

        Returns
        -------
        int
            ``sender << SENDER_SHIFT | time``.
        """
        c = self._last + 1
        if self._clock:
            c = max(c, time.time_ns() // 1000)
        if c >= 1 << 64 or (self.sender and c > TIME_MASK):
            raise UserError("signing counter exhausted")
        self._last = c
        return (self.sender << SENDER_SHIFT) | c
