"""Shared by the golden-vector generator and the protocol tests: the throwaway key and
deterministic message fillers."""

from __future__ import annotations

import hashlib
import random
import struct

from aeroctl.link import load_channels, make_gain_entry, new_message

# A fixed, public test key so the signed golden frames are reproducible. Not a rig key.
GOLDEN_KEY = hashlib.sha256(b"aeroctl golden vectors: throwaway test key, not a rig key").digest()

_INT_RANGES = {"int8_t": 8, "int16_t": 16, "int32_t": 32, "int64_t": 64}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def fill_random(msg, rng: random.Random):
    """Every field of msg set to a random in-range value (floats exactly representable)."""
    cls = type(msg)
    for field, typ, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        n = dims[0] if dims else None

        def one():
            if typ in _INT_RANGES:
                b = _INT_RANGES[typ]
                return rng.randint(-(1 << (b - 1)), (1 << (b - 1)) - 1)
            if typ == "float":
                return f32(rng.uniform(-1e3, 1e3))
            raise AssertionError(typ)

        if typ == "byte":
            setattr(msg, field, bytes(rng.randrange(256) for _ in range(n)))
        elif n is None:
            setattr(msg, field, one())
        else:
            setattr(msg, field, [one() for _ in range(n)])
    return msg


def typical_messages():
    """One plausible message per type."""
    out = {}
    m = new_message("telemetry_t")
    m.tick, m.time_us, m.enc_raw_counts = 1000, 1000000, [65535, 12]
    m.y_plunge_m, m.y_pitch_rad, m.flap_cmd_rad, m.flap_applied_rad = f32(0.0012), f32(-0.05), f32(0.1), f32(0.09)
    m.servo_pulse_us, m.n_states, m.safety_state = f32(1551.5), 12, 1
    m.xhat = [f32(0.001 * i) for i in range(12)] + [0.0] * 4
    m.error_bits, m.crc_error_count = 0x11, 3
    out["telemetry_t"] = m
    m = new_message("status_t")
    m.tick, m.uptime_us, m.protocol_version = 5, 5000, 1
    m.fw_version = b"0.1.0".ljust(16, b"\0")
    m.gain_set_hash = hashlib.sha256(b"gain set").digest()
    m.gain_set_name = b"nata-u19".ljust(32, b"\0")
    m.gain_entry_index, m.gain_entry_count, m.tick_rate_hz = 0, 1, 1000.0
    out["status_t"] = m
    m = new_message("ack_t")
    m.tick, m.seq, m.request_channel, m.request_op, m.result = 77, 4, 16, 1, 6
    m.active_gain_hash, m.active_entry_index, m.safety_state = hashlib.sha256(b"x").digest(), 0, 0
    out["ack_t"] = m
    m = new_message("hil_actuator_t")
    m.tick, m.servo_pulse_us = 123456789, f32(1499.84)
    out["hil_actuator_t"] = m
    m = new_message("command_t")
    m.utime, m.seq, m.op = 1_700_000_000_000_000, 12, 5
    m.excite_kind, m.excite_amplitude_rad, m.excite_f0_hz, m.excite_f1_hz, m.excite_duration_s = (
        2,
        f32(0.02),
        0.5,
        20.0,
        30.0,
    )
    out["command_t"] = m
    rng = random.Random(4)
    n = 12
    out["gain_entry_t"] = make_gain_entry(
        set_hash=hashlib.sha256(b"gains/sets/demo.toml").digest(),
        set_name="demo",
        entry_index=0,
        entry_count=1,
        n_states=n,
        airspeed_lo_m_s=0.0,
        airspeed_hi_m_s=25.0,
        design_airspeed_m_s=19.06,
        tick_rate_hz=1000.0,
        Phi=[[rng.uniform(-1, 1) for _ in range(n)] for _ in range(n)],
        Gamma=[rng.uniform(-1, 1) for _ in range(n)],
        L=[[rng.uniform(-1, 1)] * 2 for _ in range(n)],
        C=[[rng.uniform(-1, 1) for _ in range(n)] for _ in range(2)],
        K=[rng.uniform(-9, 9) for _ in range(n)],
        frac_bits=(14, 12, 10, 16, 8),
        seq=3,
        utime=1_700_000_000_000_001,
    )
    m = new_message("gs_heartbeat_t")
    m.utime, m.seq = 1_700_000_000_000_002, 99
    out["gs_heartbeat_t"] = m
    m = new_message("hil_sensor_t")
    m.tick, m.enc_raw_counts = 123456789, [0, 65535]
    out["hil_sensor_t"] = m
    assert set(out) == {c.type_name for c in load_channels()}
    return out
