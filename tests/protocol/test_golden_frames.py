"""C <-> Python byte-for-byte agreement on the committed golden frames, both directions."""

import json
from pathlib import Path

import pytest

from make_golden import vectors as python_vectors
from proto_golden_common import GOLDEN_KEY

from aeroctl.link import ErrorKind, FrameDecoder, load_channels
from aeroctl.link.messages import gain_entry_digest

GOLDEN = Path(__file__).resolve().parent / "golden" / "vectors.json"
VECTORS = json.loads(GOLDEN.read_text())["vectors"]


def test_golden_covers_every_channel_and_edge_cases():
    ids = {v["channel_id"] for v in VECTORS}
    assert ids == {c.id for c in load_channels()}
    frames = [bytes.fromhex(v["frame_hex"]) for v in VECTORS]
    lcm = {v["name"]: bytes.fromhex(v["lcm_hex"]) for v in VECTORS}
    assert all(f.endswith(b"\0") and 0 not in f[:-1] for f in frames)
    assert lcm["zeros_telemetry_t"][8:].count(0) > 100  # zero bytes in payload
    big = lcm["max_gain_entry_no_zero_bytes"]
    assert len(big) == load_channels().max_lcm_size and 0 not in big  # 0xFF COBS blocks
    assert any(v["counter"] == (14 << 56) | ((1 << 56) - 1) for v in VECTORS)  # the largest counter: sender 14


def test_python_reproduces_committed_golden_frames():
    assert python_vectors() == VECTORS


@pytest.mark.parametrize("v", VECTORS, ids=[v["name"] for v in VECTORS])
def test_c_encoder_produces_the_golden_frame(proto_tool, v):
    (line,) = proto_tool.encode(GOLDEN_KEY, [(v["channel_id"], v["counter"], bytes.fromhex(v["lcm_hex"]))])
    assert line == v["frame_hex"]


@pytest.mark.parametrize("direction", ["up", "down"])
@pytest.mark.parametrize("chunk", [1, 7, 4096])
def test_c_decoder_delivers_every_golden_frame(proto_tool, direction, chunk):
    mine = [v for v in VECTORS if v["direction"] == direction]
    # signed frames must arrive with increasing counters: the max-counter one goes last
    mine.sort(key=lambda v: v["counter"] or 0)
    stream = b"".join(bytes.fromhex(v["frame_hex"]) for v in mine)
    msgs, counts = proto_tool.decode(direction, GOLDEN_KEY, stream, chunk)
    assert msgs == [(v["channel_id"], bytes.fromhex(v["lcm_hex"])) for v in mine]
    assert counts["frames_ok"] == len(mine)
    assert sum(counts[k.name.lower()] for k in ErrorKind) == 0


@pytest.mark.parametrize("direction", ["up", "down"])
def test_python_decoder_delivers_every_golden_frame(direction):
    mine = sorted((v for v in VECTORS if v["direction"] == direction), key=lambda v: v["counter"] or 0)
    dec = FrameDecoder(rx_direction=direction, key=GOLDEN_KEY)
    got = dec.feed(b"".join(bytes.fromhex(v["frame_hex"]) for v in mine))
    assert [(r.channel.id, r.lcm_bytes) for r in got] == [(v["channel_id"], bytes.fromhex(v["lcm_hex"])) for v in mine]
    assert dec.dropped == 0


def test_c_and_python_gain_digests_agree(proto_tool):
    entries = [v for v in VECTORS if v["channel_id"] == load_channels().get("gain_entry_t").id]
    out = proto_tool.run(["digest"], "".join(v["lcm_hex"] + "\n" for v in entries).encode()).splitlines()
    cls = load_channels().get("gain_entry_t").msg_class
    for v, line in zip(entries, out, strict=True):
        msg = cls.decode(bytes.fromhex(v["lcm_hex"]))
        digest_hex, ok = line.split()
        assert digest_hex == gain_entry_digest(msg).hex()
        # make_gain_entry/max entries carry a valid digest; random/zeros ones do not
        assert (ok == "0") == (bytes(msg.digest) == gain_entry_digest(msg))
    assert any(line.endswith(" 0") for line in out) and any(line.endswith(" -1") for line in out)
