"""Serial framing (protocol/framing.md): ``COBS(channel id | LCM message | [auth] | CRC-32C)``
followed by a zero byte. The C twin is protocol/c/proto_frame.c; both must agree byte for
byte (tests/protocol/golden/).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

from ..errors import UserError
from .auth import AUTH_BYTES, COUNTER_BYTES, SENDER_SHIFT, SENDERS, TAG_BYTES, Signer, compute_tag
from .channels import DIRECTIONS, FRAME, Channel, ChannelTable, load_channels

CRC_BYTES = FRAME["crc_bytes"]
DELIMITER = b"\x00"


class ErrorKind(enum.IntEnum):
    """Why a received frame was dropped; same order as C ``proto_err_t``."""

    COBS = 0  # bad COBS block (delimiter inside a block)
    OVERSIZE = 1  # more than frame_max decoded bytes before a delimiter
    RUNT = 2  # shorter than channel id + CRC
    CRC = 3  # CRC-32C mismatch
    UNKNOWN_CHANNEL = 4  # id not in the channel table
    DIRECTION = 5  # channel not meant for this receiver
    FINGERPRINT = 6  # LCM type fingerprint does not match the channel's type
    DECODE = 7  # LCM payload of the wrong length
    AUTH = 8  # signed channel: missing auth block, no key, or bad tag
    REPLAY = 9  # signed channel: counter not above its sender's last accepted one
    CLOCK_AHEAD = 10  # signed channel: refused by the receiver for its signing time (the firmware's link)


def _crc32c_table() -> list[int]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ (0x82F63B78 if c & 1 else 0)
        table.append(c)
    return table


_CRC_TABLE = _crc32c_table()


def crc32c(data: bytes, crc: int = 0) -> int:
    """CRC-32C (Castagnoli), chainable like zlib.crc32; check value of b"123456789" is 0xE3069283.

    Byte-wise table (the C twin is bit-wise; both give the same value).

    Parameters
    ----------
    data : bytes
        The bytes to add.
    crc : int
        The CRC of what came before (0 to start).

    Returns
    -------
    int
        The CRC, 32 bits.
    """
    crc ^= 0xFFFFFFFF
    t = _CRC_TABLE
    for b in data:
        crc = t[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def cobs_encode(data: bytes) -> bytes:
    """Minimal COBS (no empty block after a final run of 254 non-zero bytes); no delimiter.

    Parameters
    ----------
    data : bytes
        A raw frame (:func:`build_raw_frame`).

    Returns
    -------
    bytes
        The encoding, without a zero byte; the caller appends :data:`DELIMITER`.
    """
    out = bytearray([0])
    code_at, code = 0, 1
    n = len(data)
    for i, b in enumerate(data):
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF and i + 1 < n:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS frame (without its delimiter); ValueError on a malformed one.

    Parameters
    ----------
    data : bytes
        The bytes between two delimiters.

    Returns
    -------
    bytes
        The raw frame.
    """
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise ValueError("zero byte inside COBS frame")
        end = i + code
        if end > n:
            raise ValueError("COBS block runs past the end")
        block = data[i + 1 : end]
        if 0 in block:
            raise ValueError("zero byte inside COBS block")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def frame_max(table: ChannelTable) -> int:
    """Largest decoded frame (before COBS): id + largest LCM message + auth + CRC.

    Parameters
    ----------
    table : ChannelTable
        The channel table, whose largest message sets the bound.

    Returns
    -------
    int
        Bytes; a decoder drops a longer frame as oversized.
    """
    return 1 + table.max_lcm_size + AUTH_BYTES + CRC_BYTES


def build_raw_frame(
    channel: Channel, lcm_bytes: bytes, signer: Signer | None = None, counter: int | None = None
) -> bytes:
    """The frame before COBS: ``id | lcm | [counter | tag] | crc32c LE``.

    Parameters
    ----------
    channel : Channel
        The channel the message travels on (its id; signed or not).
    lcm_bytes : bytes
        The encoded LCM message.
    signer : Signer or None
        The rig key and counter, needed on a signed channel.
    counter : int or None
        The counter to sign with (default: the signer's next one).

    Returns
    -------
    bytes
        The raw frame; a :class:`UserError` when a signed channel has no signer.
    """
    raw = bytes([channel.id]) + lcm_bytes
    if channel.signed:
        if signer is None:
            raise UserError(f"channel {channel.name} is signed: a rig key is needed")
        c = signer.next_counter() if counter is None else counter
        raw += struct.pack("<Q", c)
        raw += compute_tag(signer.key, raw)
    return raw + struct.pack("<I", crc32c(raw))


def encode_frame(channel: Channel, msg, signer: Signer | None = None, counter: int | None = None) -> bytes:
    """A complete wire frame for ``msg``, delimiter included.

    Parameters
    ----------
    channel : Channel
        The channel.
    msg : LCM message or bytes
        The message, or its encoded bytes.
    signer : Signer or None
        The rig key and counter (signed channels).
    counter : int or None
        The counter to sign with (default: the signer's next one).

    Returns
    -------
    bytes
        ``COBS(raw frame) 0``, ready to write to the link.
    """
    lcm_bytes = msg if isinstance(msg, (bytes, bytearray)) else msg.encode()
    return cobs_encode(build_raw_frame(channel, bytes(lcm_bytes), signer, counter)) + DELIMITER


def signed_body(channel: Channel, lcm_bytes: bytes, signer: Signer, counter: int | None = None) -> bytes:
    """``lcm | counter | tag`` of a signed channel.

    What travels on LCM between the ground-station tools and the bridge (protocol/framing.md,
    "Signed messages on the LCM bus"), so the bridge forwards commands without holding the
    key. :func:`frame_from_body` makes the wire frame.

    Parameters
    ----------
    channel : Channel
        A signed channel.
    lcm_bytes : bytes
        The encoded LCM message.
    signer : Signer
        The rig key and counter.
    counter : int or None
        The counter to sign with (default: the signer's next one).

    Returns
    -------
    bytes
        The body: the message, its 8-byte counter and its tag.
    """
    raw = build_raw_frame(channel, bytes(lcm_bytes), signer, counter)
    return raw[1:-CRC_BYTES]


def frame_from_body(channel: Channel, body: bytes) -> bytes:
    """The wire frame ``COBS(id | body | crc) 0`` for an already signed (or unsigned) body.

    Parameters
    ----------
    channel : Channel
        The channel (its id).
    body : bytes
        The message with its auth block (:func:`signed_body`), or a bare message.

    Returns
    -------
    bytes
        The wire frame, delimiter included.
    """
    raw = bytes([channel.id]) + bytes(body)
    return cobs_encode(raw + struct.pack("<I", crc32c(raw))) + DELIMITER


def body_counter(channel: Channel, body: bytes, key: bytes | None = None) -> int | None:
    """The counter of a signed body, or None when it has no auth block (or, given ``key``,
    when its tag is wrong).

    Parameters
    ----------
    channel : Channel
        The channel the body was published on.
    body : bytes
        The body (:func:`signed_body`).
    key : bytes or None
        The rig key, to check the tag as well.

    Returns
    -------
    int or None
        The 64-bit counter.
    """
    if not channel.signed or len(body) < channel.lcm_size + AUTH_BYTES:
        return None
    signed_part = bytes([channel.id]) + bytes(body[:-TAG_BYTES])
    if key is not None and not _ct_equal(compute_tag(key, signed_part), bytes(body[-TAG_BYTES:])):
        return None
    return struct.unpack("<Q", signed_part[-COUNTER_BYTES:])[0]


@dataclass
class Received:
    """One accepted frame."""

    channel: Channel
    message: object
    lcm_bytes: bytes
    counter: int | None = None


@dataclass
class FrameDecoder:
    """Streaming decoder: feed it bytes, get accepted messages; counts every error by kind.

    Parameters
    ----------
    rx_direction : "up" or "down"
        Channels accepted ("down" on the ground station, "up" on the firmware side).
    key : bytes, optional
        Rig key; without it every signed frame is refused (``ErrorKind.AUTH``).
    decode_messages : bool
        False: accepted frames carry ``message=None`` and only their checked LCM bytes (the
        bridge publishes the bytes; decoding them was ~8 us of its ~15 us per frame).
    """

    rx_direction: str = "down"
    key: bytes | None = None
    table: ChannelTable = field(default_factory=load_channels)
    last_counter: int = -1
    windows: dict = field(default_factory=dict)  # sender id -> its last accepted counter
    frames_ok: int = 0
    errors: dict = field(default_factory=lambda: {k: 0 for k in ErrorKind})
    decode_messages: bool = True

    def __post_init__(self):
        if self.rx_direction not in DIRECTIONS:
            raise UserError(f"rx_direction must be one of {DIRECTIONS}")
        self.max_bytes = frame_max(self.table)
        self._reset()
        self._discard = False

    def _reset(self):
        self._buf = bytearray()
        self._left = 0  # data bytes left in the current COBS block
        self._code = 0  # code byte of the current block, 0 = none yet
        self._in_frame = False

    def feed(self, data: bytes) -> list[Received]:
        """Process ``data``; return the messages completed in it, in order.

        The state machine is the C one (``proto_deframe_byte``) step for step, so both count
        the same errors for the same bytes.
        """
        out = []
        for b in data:
            if b == 0:
                if self._discard:
                    self._discard = False
                elif not self._in_frame:
                    pass  # idle delimiter
                elif self._left:
                    self._count(ErrorKind.COBS)
                else:
                    r = self.dispatch(bytes(self._buf))
                    if r is not None:
                        out.append(r)
                self._reset()
            elif self._discard:
                continue
            else:
                self._in_frame = True
                if self._left == 0:
                    if self._code and self._code != 0xFF:
                        self._append(0)
                    if self._discard:
                        continue
                    self._code, self._left = b, b - 1
                else:
                    self._append(b)
                    self._left -= 1
        return out

    def feed_bulk(self, data: bytes) -> list[Received]:
        """Like :meth:`feed` for a high-rate stream: splits on delimiters and de-COBSes whole
        frames at C speed. Counts the same error kinds; on garbage the counts can differ
        from :meth:`feed` in corner cases (a run that is both oversize and malformed counts
        once). Do not mix with :meth:`feed` on one decoder."""
        out = []
        pending = getattr(self, "_bulk", b"") + bytes(data)
        parts = pending.split(DELIMITER)
        tail = parts.pop()
        limit = self.max_bytes + self.max_bytes // 254 + 2  # largest COBS encoding of a frame
        for chunk in parts:
            if self._discard:
                self._discard = False
                continue
            if not chunk:
                continue
            if len(chunk) > limit:
                self._count(ErrorKind.OVERSIZE)
                continue
            try:
                raw = cobs_decode(chunk)
            except ValueError:
                self._count(ErrorKind.COBS)
                continue
            r = self.dispatch(raw)
            if r is not None:
                out.append(r)
        if len(tail) > limit:
            if not self._discard:
                self._count(ErrorKind.OVERSIZE)
            self._discard = True
            tail = b""
        self._bulk = tail
        return out

    def _append(self, b: int):
        if len(self._buf) >= self.max_bytes:
            self._count(ErrorKind.OVERSIZE)
            self._reset()
            self._discard = True
        else:
            self._buf.append(b)

    def _count(self, kind: ErrorKind):
        self.errors[kind] += 1
        return None

    def dispatch(self, raw: bytes) -> Received | None:
        """Check and decode one de-COBSed frame (same order of checks as C ``proto_dispatch``)."""
        if len(raw) > self.max_bytes:
            return self._count(ErrorKind.OVERSIZE)
        if len(raw) < 1 + CRC_BYTES:
            return self._count(ErrorKind.RUNT)
        if crc32c(raw[:-CRC_BYTES]) != struct.unpack("<I", raw[-CRC_BYTES:])[0]:
            return self._count(ErrorKind.CRC)
        ch = self.table.by_id.get(raw[0])
        if ch is None:
            return self._count(ErrorKind.UNKNOWN_CHANNEL)
        if ch.direction != self.rx_direction:
            return self._count(ErrorKind.DIRECTION)
        body = raw[1:-CRC_BYTES]
        counter = None
        if ch.signed:
            if len(body) < AUTH_BYTES or self.key is None:
                return self._count(ErrorKind.AUTH)
            signed_part = raw[: -CRC_BYTES - TAG_BYTES]
            tag = raw[-CRC_BYTES - TAG_BYTES : -CRC_BYTES]
            if not _ct_equal(compute_tag(self.key, signed_part), tag):
                return self._count(ErrorKind.AUTH)
            counter = struct.unpack("<Q", signed_part[-COUNTER_BYTES:])[0]
            sender = counter >> SENDER_SHIFT
            if sender >= SENDERS or counter <= self.windows.get(sender, -1):
                return self._count(ErrorKind.REPLAY)
            body = body[:-AUTH_BYTES]
        cls = ch.msg_class
        if len(body) < 8 or body[:8] != cls._get_packed_fingerprint():
            return self._count(ErrorKind.FINGERPRINT)
        if len(body) != ch.lcm_size:
            return self._count(ErrorKind.DECODE)
        msg = cls.decode(body) if self.decode_messages else None
        if counter is not None:
            self.windows[counter >> SENDER_SHIFT] = counter
            self.last_counter = counter
        self.frames_ok += 1
        return Received(ch, msg, body, counter)

    @property
    def dropped(self) -> int:
        return sum(self.errors.values())


def _ct_equal(a: bytes, b: bytes) -> bool:
    import hmac

    return hmac.compare_digest(a, b)
