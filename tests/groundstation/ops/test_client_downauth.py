"""The client's side of the authenticated downlink, against a scripted endpoint: an ack counts
only with the firmware's tag and the counter of one of the request's tries; a status only with
the tag and sent after the request; every other one is ignored, counted and named once."""

from __future__ import annotations

import pytest

from aeroctl.link import Signer, body_counter, down_key, load_channels, new_message, tagged_lcm
from aeroctl.ops.client import Client, NoAnswer

KEY = bytes(range(1, 33))


class Endpoint:
    """Answers each signed request with what ``script(request, counter)`` returns: a list of
    (type name, message, tagged?) to deliver."""

    def __init__(self, script):
        self.table = load_channels()
        self.via = "test endpoint"
        self.script = script
        self.pending = []
        self.dk = down_key(KEY)

    def send_body(self, channel_name, body):
        ch = self.table.get(channel_name)
        req = ch.msg_class.decode(body)
        for type_name, msg, tagged in self.script(req, body_counter(ch, body)):
            out = self.table.get(type_name)
            raw = tagged_lcm(self.dk, out.id, msg) if tagged else msg.encode()
            self.pending.append((out, out.msg_class.decode(raw), raw))

    def poll(self, timeout_s):
        out, self.pending = self.pending, []
        return out

    def close(self):
        pass


def ack_for(req, counter, **fields):
    a = new_message("ack_t")
    a.seq, a.request_channel, a.request_op, a.request_counter = req.seq, 16, req.op, counter
    for k, v in fields.items():
        setattr(a, k, v)
    return a


def status(rx_counter, state=0):
    s = new_message("status_t")
    s.rx_counter, s.safety_state = rx_counter, state
    return s


def client(script, logs):
    return Client(Endpoint(script), Signer(KEY), timeout_s=0.05, retries=1, log=logs.append)


def test_a_forged_ack_is_ignored_counted_and_named_once():
    logs = []
    c = client(lambda req, n: [("ack_t", ack_for(req, n, safety_state=0), False)], logs)
    with pytest.raises(NoAnswer) as e:
        c.command(2, "disarm")
    assert c.forged["ack"] == 2 and "2 ack(s)" in str(e.value)
    assert len([ln for ln in logs if "does not carry the firmware's tag" in ln]) == 1


def test_a_genuine_ack_of_another_request_is_not_an_answer():
    logs = []
    c = client(lambda req, n: [("ack_t", ack_for(req, n - 1), True)], logs)  # a replayed old one
    with pytest.raises(NoAnswer):
        c.command(2, "disarm")
    assert c.forged["ack"] == 2 and any("answers another request" in ln for ln in logs)


def test_the_tagged_ack_of_the_request_is_taken_after_a_forged_one():
    logs = []
    c = client(
        lambda req, n: [
            ("ack_t", ack_for(req, n, safety_state=0), False),
            ("ack_t", ack_for(req, n, safety_state=1), True),
        ],
        logs,
    )
    a = c.command(2, "disarm")
    assert a.safety_state == 1 and c.forged["ack"] == 1


def test_a_retry_is_answered_with_the_first_tries_ack():
    tries = []

    def script(req, n):
        tries.append(n)
        return [] if len(tries) == 1 else [("ack_t", ack_for(req, tries[0]), True)]

    c = client(script, [])
    assert c.command(10, "commit").request_counter == tries[0]


def test_status_needs_the_tag_and_must_be_sent_after_the_request():
    def script(req, n):
        return [
            ("ack_t", ack_for(req, n), True),
            ("status_t", status(n, state=0), False),
            ("status_t", status(n - 1, state=0), True),
            ("status_t", status(n, state=1), True),
        ]

    c = client(script, [])
    st, _ = c.wait_status(0.2, want_telemetry=False)
    assert st.safety_state == 1 and c.forged["status"] == 1


def test_no_authentic_status_is_no_answer():
    c = client(lambda req, n: [("ack_t", ack_for(req, n), True), ("status_t", status(n - 5), True)], [])
    with pytest.raises(NoAnswer, match="only older ones"):
        c.wait_status(0.2, want_telemetry=False)


def test_an_unbound_tagged_ack_counts_only_as_a_refusal():
    from aeroctl.ops.client import Refused

    c = client(lambda req, n: [("ack_t", ack_for(req, 0, result=0), True)], [])
    with pytest.raises(NoAnswer):
        c.command(2, "disarm")  # an OK that names no request is not an answer
    c = client(lambda req, n: [("ack_t", ack_for(req, 0, result=1), True)], [])
    with pytest.raises(Refused):
        c.check(c.command(2, "disarm"), "disarm")
