"""Downlink authentication (protocol/framing.md, "Downlink authentication"): ``ack_t`` and
``status_t`` end in an 8-byte tag, SipHash-2-4 under the downlink key over the frame's channel
id and every LCM byte before the tag. The downlink key is ``HMAC-SHA256(rig key,
DOWN_KEY_LABEL)[:16]``; the C twin is ``proto_down_key`` / ``proto_down_tag``
(protocol/c/proto_frame.c). An ack also names the signing counter of the request it answers
(``request_counter``), a status the last signed counter the firmware had accepted
(``rx_counter``): a tool accepts an ack only for a counter it signed, a status only when it is
at least the counter of the tool's request.
"""

from __future__ import annotations

import hashlib
import hmac
import struct

DOWN_KEY_LABEL = b"aeroctl downlink tag key v1"
DOWN_KEY_BYTES = 16
DOWN_TAG_BYTES = 8
TAGGED_TYPES = ("ack_t", "status_t")
_M64 = (1 << 64) - 1


def down_key(key: bytes) -> bytes:
    """The downlink key of a rig key.

    Parameters
    ----------
    key : bytes
        The 32-byte rig key.

    Returns
    -------
    bytes
        ``HMAC-SHA256(key, DOWN_KEY_LABEL)[:16]``.
    """
    return hmac.new(bytes(key), DOWN_KEY_LABEL, hashlib.sha256).digest()[:DOWN_KEY_BYTES]


def _rotl(x: int, b: int) -> int:
    return ((x << b) | (x >> (64 - b))) & _M64


def siphash24(key: bytes, data: bytes) -> int:
    """SipHash-2-4 (Aumasson & Bernstein 2012) of ``data``.

    Parameters
    ----------
    key : bytes
        16 bytes.
    data : bytes
        The message.

    Returns
    -------
    int
        The 64-bit tag (on the wire: its 8 bytes little endian).
    """
    if len(key) != DOWN_KEY_BYTES:
        raise ValueError("SipHash-2-4 needs a 16-byte key")
    k0, k1 = struct.unpack("<QQ", key)
    v = [k0 ^ 0x736F6D6570736575, k1 ^ 0x646F72616E646F6D, k0 ^ 0x6C7967656E657261, k1 ^ 0x7465646279746573]

    def rounds(n: int) -> None:
        v0, v1, v2, v3 = v
        for _ in range(n):
            v0 = (v0 + v1) & _M64
            v2 = (v2 + v3) & _M64
            v1 = _rotl(v1, 13) ^ v0
            v3 = _rotl(v3, 16) ^ v2
            v0 = _rotl(v0, 32)
            v2 = (v2 + v1) & _M64
            v0 = (v0 + v3) & _M64
            v1 = _rotl(v1, 17) ^ v2
            v3 = _rotl(v3, 21) ^ v0
            v2 = _rotl(v2, 32)
        v[:] = [v0, v1, v2, v3]

    n = len(data)
    full = n - n % 8
    words = list(struct.unpack(f"<{full // 8}Q", data[:full]))
    words.append(int.from_bytes(data[full:], "little") | ((n & 0xFF) << 56))
    for m in words:
        v[3] ^= m
        rounds(2)
        v[0] ^= m
    v[2] ^= 0xFF
    rounds(4)
    return v[0] ^ v[1] ^ v[2] ^ v[3]


def down_tag(dkey: bytes, channel_id: int, lcm_bytes: bytes) -> bytes:
    """The tag of an encoded ``ack_t`` or ``status_t``.

    Parameters
    ----------
    dkey : bytes
        The downlink key (:func:`down_key`).
    channel_id : int
        The frame channel id of the message's channel.
    lcm_bytes : bytes
        The LCM encoding; its last 8 bytes (the tag field) are not covered.

    Returns
    -------
    bytes
        8 bytes.
    """
    signed = bytes([channel_id]) + bytes(lcm_bytes[:-DOWN_TAG_BYTES])
    return struct.pack("<Q", siphash24(dkey, signed))


def tag_ok(dkey: bytes, channel_id: int, lcm_bytes: bytes) -> bool:
    """Whether an encoded ``ack_t`` or ``status_t`` carries the tag of ``dkey``.

    Parameters
    ----------
    dkey : bytes
        The downlink key (:func:`down_key`).
    channel_id : int
        The frame channel id it came on.
    lcm_bytes : bytes
        Its LCM encoding, tag last.

    Returns
    -------
    bool
        True when the tag verifies (compared in constant time).
    """
    if len(lcm_bytes) < 8 + DOWN_TAG_BYTES:
        return False
    return hmac.compare_digest(down_tag(dkey, channel_id, lcm_bytes), bytes(lcm_bytes[-DOWN_TAG_BYTES:]))


def tagged_lcm(dkey: bytes, channel_id: int, msg) -> bytes:
    """Encode a message with its tag set, as the firmware sends it.

    Parameters
    ----------
    dkey : bytes
        The downlink key (:func:`down_key`).
    channel_id : int
        The frame channel id of the message's channel.
    msg : ack_t or status_t
        The message; its ``tag`` field is set.

    Returns
    -------
    bytes
        The LCM encoding.
    """
    msg.tag = bytes(DOWN_TAG_BYTES)
    raw = msg.encode()
    msg.tag = down_tag(dkey, channel_id, raw)
    return msg.encode()


def verified_boot_id(dkey: bytes, channel_id: int, lcm_bytes: bytes, status_class) -> int | None:
    """The ``boot_id`` of an encoded ``status_t`` whose tag is the firmware's, else None.

    A heartbeat echoes it (``gs_heartbeat_t.boot_id``): the firmware takes its time only from a
    heartbeat naming its current boot (firmware/core/link.h, "The firmware's time"), which no
    frame recorded in an earlier boot can.

    Parameters
    ----------
    dkey : bytes
        The downlink key (:func:`down_key`).
    channel_id : int
        The status channel's frame id.
    lcm_bytes : bytes
        The encoded status, tag last.
    status_class : type
        The ``status_t`` class (to decode it).

    Returns
    -------
    int or None
        The boot id, or None for a status without the firmware's tag or that does not decode.
    """
    if not tag_ok(dkey, channel_id, lcm_bytes):
        return None
    try:
        return int(status_class.decode(bytes(lcm_bytes)).boot_id)
    except (ValueError, KeyError, AttributeError):
        return None
