"""``aeroctl telemetry --every N``: set the telemetry rate (one frame every N ticks; signed)

Ask the firmware for one telemetry frame every N control ticks (1 = every tick; the firmware
starts with 10, i.e. 100 Hz at a 1 kHz tick). A frame is 146 bytes on the serial line, about
1460 bits with start and stop bits: frames per second times 1460 must stay well below the baud
rate, or the firmware drops frames (the next one carries the tx_dropped error bit, the logger
counts a gap). Exit 3 if the firmware refuses.
"""

from __future__ import annotations

from ..cliutil import number_type
from ..ops.common import link_verb


ticks_between_frames = number_type(int, 1, 65535)


def register(sub) -> None:
    with link_verb(sub, __doc__, run) as p:
        p.add_argument(
            "--every", metavar="N", required=True, type=ticks_between_frames, help="ticks between frames (1..65535)"
        )


def run(args) -> int:
    from ..ops.common import run_command

    n = args.every
    run_command(args, "OP_SET_DECIMATION", f"telemetry every {n} ticks", telemetry_decimation=n)
    return 0
