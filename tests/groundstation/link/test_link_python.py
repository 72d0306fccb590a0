"""aeroctl.link on its own: COBS/CRC, key file handling, signer counter, channel-table checks,
lcm-gen on demand."""

import random

import pytest

from aeroctl.errors import UserError
from aeroctl.link import (
    KEY_ENV,
    ErrorKind,
    FrameDecoder,
    Signer,
    cobs_decode,
    cobs_encode,
    crc32c,
    encode_frame,
    generate_key_file,
    load_channels,
    load_key,
    make_command,
)
from aeroctl.link.channels import load_channels as load_table
from aeroctl.link.lcmgen import ensure_lcm_py


def test_crc32c_check_value():
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c(b"56789", crc32c(b"1234")) == 0xE3069283


@pytest.mark.parametrize("n", [0, 1, 253, 254, 255, 508, 509, 1571])
def test_cobs_roundtrip_has_no_zero_and_bounded_overhead(n):
    rng = random.Random(n)
    for data in (bytes(n), bytes(rng.randrange(1, 256) for _ in range(n)), bytes(rng.randrange(256) for _ in range(n))):
        enc = cobs_encode(data)
        assert 0 not in enc
        assert len(enc) <= n + max(1, -(-n // 254))
        assert cobs_decode(enc) == data


def test_key_file_roundtrip_and_clear_errors(tmp_path, monkeypatch):
    p = tmp_path / "rig.key"
    key = generate_key_file(p)
    assert load_key(p) == key and (p.stat().st_mode & 0o777) == 0o600
    with pytest.raises(UserError, match="exists"):
        generate_key_file(p)
    monkeypatch.setenv(KEY_ENV, str(p))
    assert load_key() == key
    monkeypatch.delenv(KEY_ENV)
    with pytest.raises(UserError, match=KEY_ENV):
        load_key()
    with pytest.raises(UserError, match="not found"):
        load_key(tmp_path / "missing.key")
    (tmp_path / "short.key").write_text("abcd\n")
    with pytest.raises(UserError, match="64 hex digits"):
        load_key(tmp_path / "short.key")
    (tmp_path / "bad.key").write_text("zz" * 32)
    with pytest.raises(UserError, match="not hex"):
        load_key(tmp_path / "bad.key")


def test_signer_counter_strictly_increases_and_follows_clock():
    s = Signer(bytes(32))
    c = [s.next_counter() for _ in range(1000)]
    assert all(b > a for a, b in zip(c, c[1:]))
    assert c[0] > 1_600_000_000 * 10**6  # microseconds since the epoch
    t = Signer(bytes(32), start=7)
    assert [t.next_counter() for _ in range(3)] == [7, 8, 9]


def test_signed_channel_needs_a_key_and_python_refuses_forgery():
    table = load_channels()
    ch = table.get("AEROCTL_COMMAND")
    msg = make_command(1, seq=1, utime=0)
    with pytest.raises(UserError, match="signed"):
        encode_frame(ch, msg)
    key = bytes(range(32))
    f = encode_frame(ch, msg, Signer(key, start=3))
    dec = FrameDecoder(rx_direction="up", key=key)
    assert len(dec.feed(f)) == 1 and dec.feed(f) == []
    assert dec.errors[ErrorKind.REPLAY] == 1
    other = FrameDecoder(rx_direction="up", key=bytes(32))
    assert other.feed(f) == [] and other.errors[ErrorKind.AUTH] == 1


def test_channel_table_mistakes_are_one_line_errors(tmp_path):
    base = 'protocol_version = 1\n[[channel]]\nid = {id}\nname = "A"\ntype = "{t}"\ndirection = "{d}"\nsigned = false\n'
    cases = [
        (base.format(id=0, t="ack_t", d="down"), "id must be"),
        (base.format(id=3, t="nope_t", d="down"), "has no protocol"),
        (base.format(id=3, t="ack_t", d="sideways"), "direction"),
        (
            base.format(id=3, t="ack_t", d="down") * 1 + base.format(id=3, t="ack_t", d="down").split("\n", 1)[1],
            "duplicate",
        ),
        ("protocol_version = 1\n", "no \\[\\[channel\\]\\]"),
        ("x = [", "channel table"),
    ]
    for text, pattern in cases:
        p = tmp_path / "c.toml"
        p.write_text(text)
        with pytest.raises(UserError, match=pattern):
            load_table(p)


def test_lcm_python_modules_are_generated_on_demand(tmp_path):
    out = ensure_lcm_py(tmp_path / "lcm_py")
    assert (out / "aeroctl_msgs" / "telemetry_t.py").exists()
    stamp = (out / ".sources.sha256").read_text()
    assert ensure_lcm_py(tmp_path / "lcm_py") == out and (out / ".sources.sha256").read_text() == stamp
