"""``aeroctl excite``: start/stop a flap excitation (signed; armed only)

Add a flap excitation to the feedback while armed: a step, a linear chirp f0 -> f1, a sine at
f0, or a PRBS (+-amplitude, a new pseudo-random bit every 1/--bit-hz s, the same sequence every
time), for a duration; 'stop' ends it. Arguments the firmware would refuse (amplitude above
{max_amplitude_deg:g} deg, a frequency at or above half its tick rate, a bit rate above it) are
refused here, before sending: a refused excitation while armed trips the rig. Exit 3 if the
firmware refuses (not armed).
"""

from __future__ import annotations

import math

from ..cliutil import finite_float
from ..errors import UserError
from ..ops.common import link_verb
from ..policy import load_policy


def register(sub) -> None:
    with link_verb(sub, __doc__, run, max_amplitude_deg=MAX_AMPLITUDE_DEG) as p:
        p.add_argument("kind", choices=("step", "chirp", "sine", "prbs", "stop"))
        p.add_argument(
            "--amplitude-deg",
            type=finite_float,
            default=1.0,
            metavar="DEG",
            help=f"flap amplitude [deg], at most {MAX_AMPLITUDE_DEG:g} (1)",
        )
        p.add_argument("--f0", type=finite_float, default=1.0, metavar="HZ", help="start frequency [Hz] (1)")
        p.add_argument("--f1", type=finite_float, default=10.0, metavar="HZ", help="chirp end frequency [Hz] (10)")
        p.add_argument(
            "--bit-hz",
            type=finite_float,
            default=20.0,
            metavar="HZ",
            help="PRBS bit rate [Hz], rounded to whole ticks per bit (20)",
        )
        p.add_argument("--duration", type=finite_float, default=5.0, metavar="S", help="duration [s], up to 600 (5)")


# The firmware's excitation limit: the policy table's, which the firmware is rendered from.
MAX_AMPLITUDE_DEG = load_policy()["excite_max_amplitude_deg"]


def check_excitation(
    kind: str, amplitude_deg: float, f0: float, f1: float, bit_hz: float, duration_s: float, tick_hz: float
) -> None:
    """Refuse here what the firmware would refuse.

    A refused excitation while armed counts as an invalid command and trips the rig (servo to
    neutral), so a typo must never reach it.

    Parameters
    ----------
    kind : str
        ``"step"``, ``"chirp"``, ``"sine"``, ``"prbs"`` or ``"stop"``.
    amplitude_deg : float
        Flap amplitude [deg], within the policy's ``excite_max_amplitude_deg``.
    f0, f1 : float
        Start and end frequency [Hz] (chirp; sine uses f0), below half the tick rate.
    bit_hz : float
        PRBS bit rate [Hz], at most the tick rate.
    duration_s : float
        Duration [s], in (0, 600].
    tick_hz : float
        The firmware's tick rate [Hz]; ``inf`` checks only what does not depend on it.
    """
    if not 0 < duration_s <= 600:
        raise UserError("--duration must be in (0, 600] s")
    if abs(amplitude_deg) > MAX_AMPLITUDE_DEG:
        raise UserError(f"--amplitude-deg must be within +-{MAX_AMPLITUDE_DEG:g} deg (the firmware's limit)")
    nyq = tick_hz / 2
    if kind in ("chirp", "sine") and not (0 <= f0 < nyq and (kind == "sine" or 0 <= f1 < nyq)):
        if math.isinf(tick_hz):  # tick rate not known yet: only the sign can be checked
            raise UserError("--f0 and --f1 must be >= 0 Hz")
        raise UserError(f"frequencies must be in [0, {nyq:g}) Hz (half the firmware's {tick_hz:g} Hz tick)")
    if kind == "prbs" and not 0 < bit_hz <= tick_hz:
        if math.isinf(tick_hz):
            raise UserError("--bit-hz must be > 0 Hz")
        raise UserError(f"--bit-hz must be in (0, {tick_hz:g}] Hz (the firmware's tick rate)")


def run(args) -> int:
    from ..ops.common import command_t, open_client, report_ack, run_command

    if args.kind == "stop":
        run_command(args, "OP_EXCITE_STOP", "excitation stop")
        return 0
    # What does not depend on the firmware's tick rate is refused before any key or link is
    # needed, so a typo gets its own message, not "no rig key" or "no answer".
    check_excitation(args.kind, args.amplitude_deg, args.f0, args.f1, args.bit_hz, args.duration, math.inf)
    cmd = command_t()
    what = f"excitation {args.kind}"
    client = open_client(args)
    try:
        status, _ = client.wait_status(client.timeout_s * (client.retries + 1), want_telemetry=False)
        check_excitation(
            args.kind, args.amplitude_deg, args.f0, args.f1, args.bit_hz, args.duration, float(status.tick_rate_hz)
        )
        f0 = args.bit_hz if args.kind == "prbs" else args.f0  # EXCITE_PRBS: f0 is the bit rate
        ack = client.check(
            client.command(
                cmd.OP_EXCITE_START,
                what,
                excite_kind=getattr(cmd, f"EXCITE_{args.kind.upper()}"),
                excite_amplitude_rad=math.radians(args.amplitude_deg),
                excite_f0_hz=f0,
                excite_f1_hz=args.f1,
                excite_duration_s=args.duration,
            ),
            what,
        )
    finally:
        client.close()
    report_ack(args, what, ack)
    return 0
