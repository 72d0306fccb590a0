"""The C decoder (ASan/UBSan) fed a stream with random corruption: every intact frame is
delivered in order, every damaged one is refused and counted under the right kind, and the
Python decoder counts exactly the same."""

import random
import struct

import pytest

from proto_golden_common import fill_random

from aeroctl.link import ErrorKind, FrameDecoder, Signer, cobs_encode, crc32c, encode_frame, load_channels, new_message
from aeroctl.link.auth import compute_tag

pytestmark = pytest.mark.slow


KEY = bytes(random.Random(99).randrange(256) for _ in range(32))  # throwaway test key
TABLE = load_channels()
UP = [c for c in TABLE if c.direction == "up"]
DOWN = [c for c in TABLE if c.direction == "down"]


def wire(raw_without_crc: bytes) -> bytes:
    raw = raw_without_crc + struct.pack("<I", crc32c(raw_without_crc))
    return cobs_encode(raw) + b"\0"


def damage_randomly(frame: bytes, rng: random.Random) -> bytes:
    """Flip, drop, insert or truncate inside the frame, never touching its delimiter."""
    body = bytearray(frame[:-1])
    how = rng.choice(["flip", "drop", "insert", "truncate"])
    i = rng.randrange(len(body))
    if how == "flip":
        body[i] ^= 1 << rng.randrange(8)
    elif how == "drop":
        del body[i]
    elif how == "insert":
        body.insert(i, rng.randrange(256))
    else:
        del body[max(1, i) :]
    return bytes(body) + b"\0"


def build_stream(seed: int, n_frames: int = 300):
    rng = random.Random(seed)
    signer = Signer(KEY, start=1)
    stream, intact, expect = bytearray(), [], {k: 0 for k in ErrorKind}
    delivered_signed, random_damaged = [], 0
    for _ in range(n_frames):
        ch = rng.choice(UP)
        msg = fill_random(new_message(ch.type_name), rng)
        lcm = msg.encode()
        kind = rng.choices(
            ["ok", "random", "oversize", "fingerprint", "channel", "direction", "forged", "wrongkey", "replay"],
            [50, 20, 3, 4, 4, 4, 5, 5, 5],
        )[0]
        if kind == "replay" and not delivered_signed:
            kind = "ok"
        if kind == "ok":
            f = encode_frame(ch, msg, signer)
            intact.append((ch.id, lcm))
            if ch.signed:
                delivered_signed.append(f)
        elif kind == "random":
            f = damage_randomly(encode_frame(ch, msg, signer), rng)
            random_damaged += 1
        elif kind == "oversize":
            f = bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1700, 3000))) + b"\0"
            expect[ErrorKind.OVERSIZE] += 1
        elif kind == "fingerprint":
            bad = bytes([lcm[0] ^ 0x80]) + lcm[1:]
            raw = bytes([ch.id]) + bad
            if ch.signed:
                raw += struct.pack("<Q", signer.next_counter())
                raw += compute_tag(KEY, raw)
            f = wire(raw)
            expect[ErrorKind.FINGERPRINT] += 1
        elif kind == "channel":
            unused = [i for i in range(1, 256) if i not in TABLE.by_id]
            f = wire(bytes([rng.choice(unused)]) + lcm)
            expect[ErrorKind.UNKNOWN_CHANNEL] += 1
        elif kind == "direction":
            d = rng.choice(DOWN)
            f = encode_frame(d, fill_random(new_message(d.type_name), rng))
            expect[ErrorKind.DIRECTION] += 1
        elif kind in ("forged", "wrongkey"):
            sch = rng.choice([c for c in UP if c.signed])
            m = fill_random(new_message(sch.type_name), rng)
            counter = signer.next_counter()
            if kind == "wrongkey":
                other = Signer(bytes(b ^ 0x5A for b in KEY), start=counter)
                f = encode_frame(sch, m, other)
            else:  # attacker edits the payload of a valid frame and fixes up the CRC
                raw = bytearray(bytes([sch.id]) + m.encode() + struct.pack("<Q", counter))
                raw += compute_tag(KEY, bytes(raw))
                raw[10] ^= 0x01
                f = wire(bytes(raw))
            expect[ErrorKind.AUTH] += 1
        else:  # replay an earlier accepted signed frame, byte for byte
            f = rng.choice(delivered_signed)
            expect[ErrorKind.REPLAY] += 1
        stream += f
        if rng.random() < 0.05:
            stream += bytes(rng.randrange(1, 256) for _ in range(rng.randrange(1, 40))) + b"\0"
            random_damaged += 1  # line noise between frames
    return bytes(stream), intact, expect, random_damaged


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("chunk", [1, 64])
def test_c_decoder_under_random_corruption(proto_tool, seed, chunk):
    stream, intact, expect, random_damaged = build_stream(seed)
    msgs, counts = proto_tool.decode("up", KEY, stream, chunk)
    assert msgs == intact
    assert counts["frames_ok"] == len(intact)
    for kind in (
        ErrorKind.FINGERPRINT,
        ErrorKind.UNKNOWN_CHANNEL,
        ErrorKind.DIRECTION,
        ErrorKind.AUTH,
        ErrorKind.REPLAY,
    ):
        assert counts[kind.name.lower()] == expect[kind], kind
    # random damage lands in the framing/CRC counters (a flip to 0x00 can split a frame in
    # two; an inserted byte in a maximum-size gain entry makes it oversize)
    assert counts["oversize"] >= expect[ErrorKind.OVERSIZE]
    framing = sum(counts[k] for k in ("cobs", "runt", "crc", "decode"))
    framing += counts["oversize"] - expect[ErrorKind.OVERSIZE]
    assert random_damaged <= framing <= 2 * random_damaged
    # the Python reference decoder agrees on every counter
    py = FrameDecoder(rx_direction="up", key=KEY)
    got = py.feed(stream)
    assert [(r.channel.id, r.lcm_bytes) for r in got] == intact
    assert {k.name.lower(): v for k, v in py.errors.items()} == {
        k.name.lower(): counts[k.name.lower()] for k in ErrorKind
    }


def test_c_decoder_without_key_refuses_every_signed_frame(proto_tool):
    signer = Signer(KEY, start=5)
    frames = [encode_frame(c, new_message(c.type_name), signer) for c in UP]
    msgs, counts = proto_tool.decode("up", None, b"".join(frames))
    assert [cid for cid, _ in msgs] == [c.id for c in UP if not c.signed]
    assert counts["auth"] == sum(c.signed for c in UP)
