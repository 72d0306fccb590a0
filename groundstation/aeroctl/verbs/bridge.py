"""``aeroctl bridge``: serial link <-> LCM: publish firmware frames, forward signed commands

Open the firmware's serial device (a /dev/tty*, a pty or a socket:// URL), publish every
received frame on LCM under its channel name and write the up channels published on LCM (signed
by the tools) to the link. Reconnects when the device disappears; with a key it also sends the
ground-station heartbeat (5 Hz) the firmware needs while armed.
"""

from __future__ import annotations

import signal

from ..cliutil import add_verb, number_type
from ..link import KEY_ENV, load_key
from ..ops.bus import add_lcm_arg
from ..ops.client import DEFAULT_BAUD
from ..ops.common import baud_rate


# --duration, --max-age
positive_seconds = number_type(float, 0, None, lo_open=True, unit="s")


def add_duration_arg(parser) -> None:
    """``--duration S``: stop after S seconds, else run until Ctrl-C or SIGTERM.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The verb's parser (``aeroctl bridge``, ``aeroctl log``).
    """
    parser.add_argument(
        "--duration",
        type=positive_seconds,
        default=None,
        metavar="S",
        help="stop after S seconds (default: until Ctrl-C or SIGTERM)",
    )


def register(sub) -> None:
    p = add_verb(sub, __doc__)
    p.add_argument("--port", metavar="DEV", required=True, help="serial device, pty or socket:// URL")
    p.add_argument(
        "--baud",
        type=baud_rate,
        default=DEFAULT_BAUD,
        help=f"baud rate of a real UART (default {DEFAULT_BAUD}, the board's; ignored by ptys)",
    )
    add_lcm_arg(p)
    p.add_argument(
        "--key-file",
        metavar="FILE",
        default=None,
        help=f"rig key for the heartbeat (default: ${KEY_ENV}; without one no "
        "heartbeat is sent and arming trips on link loss)",
    )
    p.add_argument("--no-heartbeat", action="store_true", help="never send the heartbeat")
    p.add_argument(
        "--max-age",
        type=positive_seconds,
        default=5.0,
        metavar="S",
        help="with a key: do not forward a signed frame signed more than S s ago, e.g. "
        "from a replayed LCM log (default 5)",
    )
    add_duration_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from ..ops.bridge import Bridge

    key = None
    if not args.no_heartbeat and (args.key_file or os.environ.get(KEY_ENV)):
        key = load_key(args.key_file)
    b = Bridge(args.port, args.lcm_url, key=key, baudrate=args.baud, max_age_s=args.max_age)
    signal.signal(signal.SIGTERM, lambda *_: b.stop.set())
    try:
        b.run(duration_s=args.duration)
    except KeyboardInterrupt:
        b.stop.set()
    return 0
