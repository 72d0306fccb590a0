"""Seed programs for tests/firmware/fuzz/fuzz_rig.c: upload, commit, arm, fly with
moving encoders and heartbeats, HIL frames, a stalled UART, excite, disarm, save, reboot from flash, corrupt flash, cut the
power during a save. libFuzzer mutates from these; the op encoding is fuzz_rig.c's.

Run: python tests/fuzz/make_rig_corpus.py tests/firmware/fuzz/rig_corpus
"""

import struct
import sys
from pathlib import Path

RAW, CMD, ENTRY, TICKS, HEARTBEAT, REPLAY, REBOOT, CORRUPT, POWER_CUT, READ_FAIL, STATUS, HIL, STALL = range(13)
ARM, DISARM, AIRSPEED, EXC_START, EXC_STOP, DECIM, SAVE, STATUS_OP, COMMIT, TEST_END = 1, 2, 4, 5, 6, 7, 8, 9, 10, 11


def f32(v=None, raw=None):
    if raw is not None:
        return bytes([250]) + struct.pack("<f", raw)
    return bytes([0, int(round(v * 4)) & 0xFF])


def cmd(op, airspeed=None, kind=0, amp=0.0, f0=0.0, f1=0.0, dur=0.0, decim=10, index=0, hash_active=True):
    opb = op | (0x40 if airspeed is not None else 0)
    out = bytes([CMD, opb])
    if airspeed is not None:
        out += f32(airspeed)
    out += bytes([kind]) + f32(amp) + f32(f0) + f32(f1) + f32(dur) + struct.pack("<h", decim) + bytes([index & 0xFF])
    out += bytes([0]) if hash_active else bytes([250, 1])
    return out


def entry(index=0, count=1, hash_sel=0):
    return bytes([ENTRY, index | ((count - 1) << 2) | (hash_sel << 4)])


def ticks(n, motion=1):
    return bytes([TICKS, n - 1, motion])


def heartbeat():
    """A heartbeat echoing the boot id (its byte < 0x80): the firmware's time, without which it
    takes no other signed frame (firmware/core/link.h)."""
    return bytes([HEARTBEAT, 0])


def fly(n_blocks):
    out = b""
    for _ in range(n_blocks):
        out += heartbeat() + ticks(200, 1)
    return out


def seeds():
    up = heartbeat() + entry(0, 2) + ticks(1) + entry(1, 2) + ticks(1) + cmd(COMMIT) + ticks(1)
    armed = up + cmd(AIRSPEED, airspeed=15.0) + ticks(200) + ticks(50) + cmd(ARM) + fly(3)
    yield "armed_fly", armed
    yield (
        "armed_excite_disarm",
        armed + cmd(EXC_START, kind=1, amp=0.25, f0=2.0, f1=8.0, dur=2.0) + fly(4) + cmd(DISARM) + ticks(100),
    )
    yield (
        "save_reboot",
        armed
        + cmd(DISARM)
        + ticks(10)
        + cmd(SAVE)
        + ticks(2)
        + bytes([REBOOT])
        + heartbeat()
        + ticks(200)
        + cmd(AIRSPEED, airspeed=15.0)
        + ticks(5)
        + cmd(ARM)
        + fly(2),
    )
    yield (
        "power_cut_save",
        up + bytes([POWER_CUT]) + struct.pack("<H", 700) + cmd(SAVE) + ticks(3) + bytes([REBOOT]) + ticks(3),
    )
    yield (
        "corrupt_flash",
        up + cmd(SAVE) + ticks(2) + bytes([CORRUPT, 0]) + struct.pack("<H", 100) + bytes([0x10, REBOOT]) + ticks(3),
    )
    yield (
        "replay_floor",
        armed
        + bytes([REPLAY])
        + ticks(2)
        + bytes([CORRUPT, 1])
        + struct.pack("<H", 4)
        + bytes([0x01, REBOOT, REPLAY])
        + heartbeat()
        + bytes([REPLAY])
        + ticks(2),
    )
    yield (
        "arm_commit_same_tick",
        up
        + cmd(AIRSPEED, airspeed=15.0)
        + ticks(200)
        + ticks(50)
        + entry(0, 1, 1)
        + ticks(1)
        + cmd(ARM)
        + cmd(COMMIT)
        + ticks(3),
    )
    yield "test_end_armed", armed + cmd(TEST_END) + ticks(2) + cmd(DISARM) + cmd(TEST_END) + ticks(2)
    yield "glitch_armed", armed + ticks(5, 3) + struct.pack("<hh", 3000, -2000) * 5 + ticks(100)
    yield (
        "old_boot_heartbeat",
        heartbeat()
        + ticks(2)
        + bytes([REBOOT, HEARTBEAT, 0x81])
        + cmd(STATUS_OP)
        + heartbeat()
        + cmd(STATUS_OP)
        + ticks(3),
    )
    yield "status_flood", bytes([STATUS, 15, RAW, 8]) + b"\x00\x01\x02\x00\xff\xfe\x00\x11" + ticks(3)


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for name, data in seeds():
        (out / name).write_bytes(bytes([2]) + data)  # config: emulator ops, no HIL input
    (out / "hil_stall").write_bytes(bytes([3]) + bytes([11, 1, 0, 2, 0, 12, 40]) + bytes([TICKS, 60, 1]) * 3)


if __name__ == "__main__":
    main()
