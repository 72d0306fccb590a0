"""Per-sender replay windows on the ground-station side: a tool signs as a
sender (the counter's top byte), the Python twin of the receiver keeps one window per sender,
and a request the firmware refused as signed ahead of its time is reported as a clock problem,
not a key problem."""

from __future__ import annotations

import pytest

from aeroctl.errors import UserError
from aeroctl.link import FrameDecoder, Signer, encode_frame, load_channels, new_message, wire_const
from aeroctl.link.auth import SENDER_SHIFT, TIME_MASK, counter_sender, counter_time
from aeroctl.ops.client import refusal_text

KEY = bytes(range(32))


def test_the_sender_id_is_the_counters_top_byte(monkeypatch):
    monkeypatch.setenv("AEROCTL_SENDER_ID", "3")
    s = Signer(KEY)
    c1, c2 = s.next_counter(), s.next_counter()
    assert counter_sender(c1) == 3 and c2 > c1 and counter_time(c2) > counter_time(c1)
    assert counter_time(c1) > 1_700_000_000_000_000  # wall-clock microseconds
    monkeypatch.delenv("AEROCTL_SENDER_ID")
    assert counter_sender(Signer(KEY).next_counter()) == 0
    for bad in ("1", "15", "16", "-2", "x"):  # 1 is the bridge's, 15 the firmware's boot counter
        monkeypatch.setenv("AEROCTL_SENDER_ID", bad)
        with pytest.raises(UserError, match="AEROCTL_SENDER_ID") as e:
            Signer(KEY)
        assert "\n" not in str(e.value)


def _status_frame(table, counter):
    m = new_message("command_t")
    m.op = wire_const("command_t", "OP_STATUS")
    return encode_frame(table.get("AEROCTL_COMMAND"), m.encode(), Signer(KEY, start=1), counter=counter)


def test_one_senders_clock_never_refuses_anothers_frames():
    table = load_channels()
    dec = FrameDecoder(rx_direction="up", key=KEY, table=table)
    t = 1_766_500_000_000_000
    fast = (2 << SENDER_SHIFT) | (t + 50_000_000)  # another PC, 50 s fast, its own id
    assert len(dec.feed(_status_frame(table, t))) == 1
    assert len(dec.feed(_status_frame(table, fast))) == 1
    assert len(dec.feed(_status_frame(table, t + 1))) == 1  # one shared counter refused it
    assert len(dec.feed(_status_frame(table, t))) == 0  # within a sender: a replay
    from aeroctl.link import ErrorKind

    assert dec.errors[ErrorKind.REPLAY] == 1
    assert dec.windows == {0: t + 1, 2: fast}
    assert TIME_MASK == (1 << 56) - 1


def test_a_clock_ahead_refusal_names_the_clock_not_the_key():
    a = new_message("ack_t")
    a.result = wire_const("ack_t", "NACK_CLOCK_AHEAD")
    a.safety_state = wire_const("status_t", "STATE_ARMED")
    a.limit_value = 50.2
    text = refusal_text("disarm", a)
    assert "clock is 50.2 s ahead" in text and "the key is fine" in text, text
    assert "wrong rig key" not in text and "\n" not in text


def test_a_no_time_refusal_says_what_gives_the_firmware_its_time():
    a = new_message("ack_t")
    a.result = wire_const("ack_t", "NACK_NO_TIME")
    text = refusal_text("arm", a)
    assert "no time yet this boot" in text and "bridge running with the rig key" in text, text
    assert "\n" not in text
