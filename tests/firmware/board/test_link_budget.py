"""The serial line's budget: the firmware's default telemetry (every `telemetry_decimation`
ticks at the default tick), its 2 Hz status and the heartbeat acks must fit the default
baud rate of the board with room to spare. At 115200 Bd (the first default) the 146-byte
telemetry frame at 100 Hz alone needed 127 % of the line: on the real board the outbox
overflowed and frames were dropped (RELIABILITY.md F6); pty and QEMU links have no baud rate,
so no other test could see it. Frame sizes come from the Python twin of the framing, worst
case over random contents (COBS overhead depends on the bytes)."""

from __future__ import annotations

import re

import numpy as np

from aeroctl.link import encode_frame, load_channels, new_message
from aeroctl.paths import REPO_ROOT

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
MAX_UTILISATION = 0.5


def _c_default(path: str, pattern: str) -> int:
    m = re.search(pattern, (REPO_ROOT / path).read_text())
    assert m, f"{path}: no match for {pattern!r}"
    return int(m.group(1))


def _worst_frame(table, type_name: str, fill) -> int:
    rng = np.random.default_rng(5)
    worst = 0
    for _ in range(200):
        m = new_message(type_name)
        fill(m, rng)
        worst = max(worst, len(encode_frame(table.get(type_name), m)))
    return worst


def _fill_telemetry(m, rng):
    m.tick, m.time_us = int(rng.integers(1, 2**31)), int(rng.integers(1, 2**62))
    m.enc_raw_counts = [int(x) for x in rng.integers(0, 65536, 2)]
    for f in ("y_plunge_m", "y_pitch_rad", "flap_cmd_rad", "flap_applied_rad", "servo_pulse_us"):
        setattr(m, f, float(rng.normal()))
    m.n_states = 16
    m.xhat = [float(x) for x in rng.normal(size=16)]
    for f in ("error_bits", "frames_dropped_count", "crc_error_count", "tick_overrun_count", "auth_failure_count"):
        setattr(m, f, int(rng.integers(0, 2**31)))


def _fill_status(m, rng):
    m.tick, m.uptime_us = int(rng.integers(1, 2**31)), int(rng.integers(1, 2**62))
    m.fw_version = bytes(rng.integers(1, 256, 16).astype(np.uint8))
    m.gain_set_hash = bytes(rng.integers(0, 256, 32).astype(np.uint8))
    m.gain_set_name = bytes(rng.integers(1, 256, len(m.gain_set_name)).astype(np.uint8))
    m.rig_model_hash = bytes(rng.integers(0, 256, 32).astype(np.uint8))


def _fill_ack(m, rng):
    m.tick, m.seq = int(rng.integers(1, 2**31)), int(rng.integers(1, 2**31))
    m.active_gain_hash = bytes(rng.integers(0, 256, 32).astype(np.uint8))


def _frames():
    """Worst-case wire bytes of a telemetry, a status and an ack frame."""
    table = load_channels()
    return (
        _worst_frame(table, "telemetry_t", _fill_telemetry),
        _worst_frame(table, "status_t", _fill_status),
        _worst_frame(table, "ack_t", _fill_ack),
    )


def test_default_telemetry_fits_the_default_baud_rate():
    baud = _c_default("firmware/board/board.h", r"\.link_baud\s*=\s*(\d+)u")
    tick_hz = _c_default("firmware/board/board.h", r"\.tick_hz\s*=\s*(\d+)u")
    from aeroctl.policy import load_policy

    decimation = int(load_policy()["telemetry_decimation_ticks"])  # gains/policy.toml
    tlm, status, ack = _frames()
    # telemetry, the periodic status (2 Hz) and, generously, 15 acks per second for the
    # operator's commands (heartbeats are not acked)
    bytes_per_s = tlm * tick_hz / decimation + status * 2 + ack * 15
    utilisation = bytes_per_s * BITS_PER_BYTE / baud
    assert 140 <= tlm <= 160, tlm  # the frame this budget was written for
    assert utilisation <= MAX_UTILISATION, (
        f"{bytes_per_s:.0f} B/s down the link is {utilisation:.0%} of {baud} Bd: raise the board's "
        f"default link_baud or the default telemetry decimation"
    )


def test_full_rate_telemetry_fits_the_default_baud_rate():
    """Every tick's telemetry (decimation 1, 1 kHz) with the status and acks fits the
    board's default link with a quarter of it to spare; 921600 Bd (the previous default) did not."""
    baud = _c_default("firmware/board/board.h", r"\.link_baud\s*=\s*(\d+)u")
    tick_hz = _c_default("firmware/board/board.h", r"\.tick_hz\s*=\s*(\d+)u")
    tlm, status, ack = _frames()
    bits_per_s = (tlm * tick_hz + status * 2 + ack * 15) * BITS_PER_BYTE
    assert bits_per_s <= 0.75 * baud, f"{bits_per_s / baud:.0%} of {baud} Bd"
    assert bits_per_s > 921600, "the previous default could not carry it"


def test_the_old_default_did_not_fit():
    # the same arithmetic at 115200 Bd: the check can fail
    table = load_channels()
    tlm = _worst_frame(table, "telemetry_t", _fill_telemetry)
    assert tlm * 100 * BITS_PER_BYTE / 115200 > 1.0
