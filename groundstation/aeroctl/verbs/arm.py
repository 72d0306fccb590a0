"""``aeroctl arm``: arm the controller (signed; the active gain set must match)

Arm now (experiment A: at any time, also into a growing oscillation; C: before the wing is
disturbed), or with --on-release (experiment B) let the firmware arm itself on the first tick
the wing moves after a hold (both encoders still for 0.2 s; a hold over 60 s, a DISARM or a
silent ground station cancels it, 'aeroctl status' says how). The firmware refuses unless its
active gain set is the one given (--gains FILE or --hash HEX), so nobody flies a set by mistake.
With --gains, the firmware also refuses a set designed for another rig model than its own
(rig_mismatch, exit 3). If it acknowledges the arm but names another active set, this sends
DISARM and exits 5. After the ack it watches the firmware for {heartbeat_check_s:g} s: when the
firmware refuses the bridge's heartbeats (a wrong key) it trips, and this exits 3 saying so.
Exit 3 on a refusal (with its cause, e.g. 'stall condition present: pitch 14.1° > 13°'), 4
without an answer.
"""

from __future__ import annotations

from ..errors import UserError
from ..ops.common import link_verb


def register(sub) -> None:
    with link_verb(sub, __doc__, run, heartbeat_check_s=HEARTBEAT_CHECK_S) as p:
        g = p.add_mutually_exclusive_group(required=True)
        g.add_argument("--gains", metavar="FILE", help="gain-set file the firmware must be running")
        g.add_argument("--hash", metavar="HEX", help="its set hash (64 hex digits, as 'aeroctl status' shows)")
        p.add_argument(
            "--on-release",
            action="store_true",
            help="wait disarmed but ready; the firmware arms on the first motion after a hold",
        )


# the firmware trips on heartbeat after 0.5 s of silence; watch a little longer
HEARTBEAT_CHECK_S = 0.8


def arm_checked(client, h: bytes, rig: bytes = bytes(32), on_release: bool = False):
    """ARM (or ARM_ON_RELEASE) expecting set ``h``, checked against what the firmware then reports.

    An OK that names another set is disarmed at once and raised as WrongGainSet (exit 5).

    Parameters
    ----------
    client : Client
        The link to the firmware.
    h : bytes
        The 32-byte hash of the gain set the operator means to fly.
    rig : bytes
        The set's ``[meta] model_sha256`` (all zero: the rig model is not checked).
    on_release : bool
        Send ARM_ON_RELEASE: the firmware arms itself on the first motion after a hold.

    Returns
    -------
    ack_t
        The ack, once it is OK and names ``h`` as active.
    """
    from ..ops.client import NoAnswer, Refused, WrongGainSet
    from ..ops.common import command_t

    cmd = command_t()
    what = "arm on release" if on_release else "arm"
    op = cmd.OP_ARM_ON_RELEASE if on_release else cmd.OP_ARM
    ack = client.check(client.command(op, what, expect_gain_set_hash=h, expect_rig_model_hash=rig), what)
    got = bytes(ack.active_gain_hash)
    if got == h:
        return ack
    try:
        client.check(client.command(cmd.OP_DISARM, "disarm"), "disarm")
        disarm = "sent DISARM: disarmed"
    except (Refused, NoAnswer) as exc:
        disarm = f"sent DISARM, which failed ({exc}): disarm by hand"
    raise WrongGainSet(
        f"{what}: the firmware acknowledged the arm but reports gain set "
        f"{got.hex()[:16]} active, not the expected {h.hex()[:16]}; {disarm}"
    )


def check_heartbeats_accepted(client, what: str, on_release: bool) -> None:
    """After an accepted arm: the firmware must still be armed (or waiting for the release)
    once its heartbeat timeout has passed.

    A heartbeat trip or cancel means it refuses the heartbeats it gets (the bridge signs them
    with another key) and is raised as Refused.

    Parameters
    ----------
    client : Client
        The link to the firmware.
    what : str
        The request, for the message (``"arm"``).
    on_release : bool
        The arm was an arm on release (a heartbeat cancel, not a trip, then says so).
    """
    import time

    from ..ops.client import Refused
    from ..ops.names import release_name, state_name, trip_name

    end = time.monotonic() + HEARTBEAT_CHECK_S
    while (left := end - time.monotonic()) > 0:
        client.ep.poll(min(left, 0.05))
    st, _ = client.wait_status(client.timeout_s * (client.retries + 1), want_telemetry=False)
    trip, rel = trip_name(st.trip_reason), release_name(getattr(st, "arm_on_release", 0))
    if trip == "heartbeat" or rel == "cancelled_heartbeat":
        raise Refused(
            f"{what}: accepted, then the firmware heard no valid heartbeat for 0.5 s and "
            f"{'cancelled the arm on release' if on_release else 'tripped'} (state "
            f"{state_name(st.safety_state)}): it refuses the heartbeats it gets; is "
            "'aeroctl bridge' running with this rig's key? (its log names refused frames)"
        )


def run(args) -> int:
    from ..ops.common import open_client

    rig = bytes(32)
    if args.gains:
        from ..gainset import load_gainset

        gs = load_gainset(args.gains, verify=False)  # its hashes only: upload verified it
        h, rig = gs.set_hash(), bytes.fromhex(gs.meta["model_sha256"])
    else:
        try:
            h = bytes.fromhex(args.hash)
        except ValueError:
            h = b""
        if len(h) != 32:
            raise UserError("--hash must be 64 hex digits")
    what = "arm on release" if args.on_release else "arm"
    client = open_client(args)
    try:
        ack = arm_checked(client, h, rig, args.on_release)
        check_heartbeats_accepted(client, what, args.on_release)
    finally:
        client.close()
    from ..ops.common import report_ack

    note = "; waiting for the release: the firmware arms on the first motion after a hold" if args.on_release else ""
    report_ack(args, what, ack, note)
    return 0
