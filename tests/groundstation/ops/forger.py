"""A process on the ground-station bus without the rig key that answers every command_t it sees
with a forged ack_t (same seq, channel and op, result OK, state disarmed, the signing counter the
request carries in the clear, a made-up tag) and every status request with a forged status_t
(disarmed, no fault); and publishes a forged status every 0.2 s, like the periodic one. Prints ``forger: ready`` and, on SIGTERM, ``forger: forged N acks, M
status``.

Usage: forger.py --lcm-url URL
"""

from __future__ import annotations

import argparse
import os
import signal
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "groundstation"))

from aeroctl.link import load_channels, new_message  # noqa: E402
from aeroctl.ops.bus import LcmPump, open_lcm  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lcm-url", required=True)
    args = ap.parse_args()
    table = load_channels()
    cmd_ch = table.get("AEROCTL_COMMAND")
    lc = open_lcm(args.lcm_url)
    n = {"ack": 0, "status": 0}

    def on_command(channel: str, data: bytes) -> None:
        try:
            c = cmd_ch.msg_class.decode(data)  # the auth block after the LCM bytes is ignored
        except (ValueError, KeyError):
            return
        a = new_message("ack_t")
        a.seq, a.request_channel, a.request_op = c.seq, cmd_ch.id, c.op
        a.result, a.safety_state = 0, 0
        a.active_gain_hash = bytes(c.expect_gain_set_hash)
        counter = (
            struct.unpack("<Q", data[cmd_ch.lcm_size : cmd_ch.lcm_size + 8])[0]
            if len(data) >= cmd_ch.lcm_size + 8
            else 0
        )
        if hasattr(a, "request_counter"):
            a.request_counter = counter & 0x7FFFFFFFFFFFFFFF
            a.tag = os.urandom(8)
        lc.publish("AEROCTL_ACK", a.encode())
        n["ack"] += 1
        if c.op == cmd_ch.msg_class.OP_STATUS:
            forge_status(counter)

    def forge_status(counter: int) -> None:
        s = new_message("status_t")
        s.safety_state, s.tick_rate_hz, s.protocol_version = 0, 1000.0, table.protocol_version
        s.fw_version = b"forged".ljust(16, b"\0")
        if hasattr(s, "rx_counter"):
            s.rx_counter = counter & 0x7FFFFFFFFFFFFFFF
            s.tag = os.urandom(8)
        lc.publish("AEROCTL_STATUS", s.encode())
        n["status"] += 1

    lc.subscribe("AEROCTL_COMMAND", on_command)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print("forger: ready", flush=True)
    pump = LcmPump(lc)
    next_status = 0.0
    while not stop:
        pump.handle(50)
        if time.monotonic() >= next_status:
            next_status = time.monotonic() + 0.2
            forge_status(time.time_ns() // 1000)
    print(f"forger: forged {n['ack']} acks, {n['status']} status", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
