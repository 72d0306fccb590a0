"""The operator sees names, never codes: status and refusals are built from the LCM constants."""

from __future__ import annotations

import math

from aeroctl.link import new_message, wire_const
from aeroctl.ops.client import refusal_text, status_dict
from aeroctl.ops.names import error_bit_names, refusal_cause


def _bit(name: str) -> int:
    return 1 << wire_const("status_t", name)


def _cond(trip: str) -> int:
    return 1 << (wire_const("status_t", "ERRBIT_COND_FIRST") + wire_const("status_t", trip))


def test_a_refused_arm_names_the_condition_with_its_value_and_threshold():
    a = new_message("ack_t")
    a.result, a.safety_state = wire_const("ack_t", "NACK_BAD_STATE"), wire_const("status_t", "STATE_DISARMED")
    a.refusal = wire_const("ack_t", "REFUSE_LIMIT_EXCEEDED")
    a.error_bits = _bit("ERRBIT_SERVO_NEUTRAL") | _cond("TRIP_STALL")
    a.y_pitch_rad, a.limit_value = math.radians(14.1), math.radians(13.0)
    text = refusal_text("arm", a)
    assert "stall condition present: pitch 14.1° > 13°" in text and "state disarmed" in text, text
    a.y_pitch_rad, a.limit_value = math.radians(-15.4), math.radians(-15.0)
    assert "pitch -15.4° < -15°" in refusal_cause(a)
    a.refusal = wire_const("ack_t", "REFUSE_IN_FAULT")
    a.safety_state = wire_const("status_t", "STATE_FAULT")
    assert "aeroctl reset" in refusal_text("arm", a)
    a.refusal = 0  # a refusal without a safety cause: the result and the state
    assert "not allowed while fault" in refusal_text("upload", a)


def test_status_names_every_bit_and_code():
    s = new_message("status_t")
    s.safety_state = wire_const("status_t", "STATE_FAULT")
    s.trip_reason = wire_const("status_t", "TRIP_SENSOR_INCONSISTENT")
    s.arm_on_release = wire_const("status_t", "RELEASE_CANCELLED_HOLD_TIMEOUT")
    s.error_bits = _bit("ERRBIT_WING_HELD") | _bit("ERRBIT_SERVO_NEUTRAL") | _cond("TRIP_PLUNGE_TRAVEL")
    d = status_dict(s)
    assert (d["state"], d["trip_reason"], d["arm_on_release"]) == (
        "fault",
        "sensor_inconsistent",
        "cancelled_hold_timeout",
    )
    assert d["conditions"] == ["plunge_travel"] and set(d["flags"]) == {"wing_held", "servo_neutral"}
    flags, conds = error_bit_names(_bit("ERRBIT_TX_DROPPED") | _cond("TRIP_HEARTBEAT"))
    assert flags == ["tx_dropped"] and conds == ["heartbeat"]


def test_status_print_shows_no_raw_numbers(capsys):
    from aeroctl.verbs.status import print_status

    s = new_message("status_t")
    s.error_bits = _bit("ERRBIT_ARM_ON_RELEASE") | _bit("ERRBIT_WING_HELD")
    s.arm_on_release = wire_const("status_t", "RELEASE_HELD")
    print_status(status_dict(s))
    out = capsys.readouterr().out
    assert "arm on release held" in out and "wing_held, arm_on_release" in out
    assert "0x" not in out and "error bits" not in out, out
