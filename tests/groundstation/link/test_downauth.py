"""Downlink tags in Python (aeroctl.link.downauth): SipHash-2-4 against the published vectors,
the tag of an ack/status, and what breaks it."""

from __future__ import annotations

import pytest

from aeroctl.link import down_key, load_channels, new_message, tag_ok, tagged_lcm
from aeroctl.link.downauth import siphash24

# key 00..0f, message 00..n-1, the tag as 8 bytes little endian (the paper's example is n = 15)
VECTORS = {
    0: "310e0edd47db6f72",
    1: "fd67dc93c539f874",
    8: "6224939a79f5f593",
    15: "e545be4961ca29a1",
    63: "724506eb4c328a95",
}


@pytest.mark.parametrize("n", sorted(VECTORS))
def test_siphash24_published_vectors(n):
    assert siphash24(bytes(range(16)), bytes(range(n))).to_bytes(8, "little").hex() == VECTORS[n]
    assert siphash24(bytes(range(16)), bytes(range(15))) == 0xA129CA6149BE45E5


def test_tags_verify_only_unchanged_messages_under_the_rig_key():
    table = load_channels()
    dk = down_key(bytes(range(32)))
    assert len(dk) == 16 and dk != down_key(bytes(32))
    for type_name in ("ack_t", "status_t"):
        ch = table.get(type_name)
        m = new_message(type_name)
        m.tick, m.safety_state = 1234, 1
        raw = tagged_lcm(dk, ch.id, m)
        assert len(raw) == ch.lcm_size and tag_ok(dk, ch.id, raw)
        assert not tag_ok(down_key(bytes(32)), ch.id, raw)  # another rig's key
        assert not tag_ok(dk, ch.id ^ 1, raw)  # another channel
        for at in (8, 20, len(raw) - 9, len(raw) - 1):  # any byte changed
            bad = bytearray(raw)
            bad[at] ^= 0x01
            assert not tag_ok(dk, ch.id, bytes(bad))
        assert not tag_ok(dk, ch.id, raw[:-8] + bytes(8))  # no tag
