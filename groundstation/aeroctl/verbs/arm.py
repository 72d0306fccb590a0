"""``aeroctl arm``: arm the controller, naming the gain set the operator means to fly."""

from __future__ import annotations

from ..errors import UserError
from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("arm", help="arm the controller (signed; the active gain set must match)",
                       description="Arm. The firmware refuses unless its active gain set is the "
                       "one given (--gains FILE or --hash HEX), so nobody flies a set by mistake. "
                       "With --gains, the firmware also refuses a set designed for another rig "
                       "model than its own (rig_mismatch, exit 3). "
                       "If it acknowledges the arm but names another active set, this sends "
                       "DISARM and exits 5. Exit 3 on a refusal, 4 without an answer.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--gains", metavar="FILE", help="gain-set file the firmware must be running")
    g.add_argument("--hash", metavar="HEX", help="its set hash (64 hex digits, as 'aeroctl status' shows)")
    add_link_args(p)
    p.set_defaults(func=run)


def arm_checked(client, h: bytes, rig: bytes = bytes(32)):
    """ARM expecting set ``h`` (and, unless all zero, rig model ``rig``: the set's
    ``[meta] model_sha256``); the ack, once it is OK and names ``h`` as active. An OK that
    names another set is disarmed at once and raised as WrongGainSet (exit 5)."""
    from ..ops.client import NoAnswer, Refused, WrongGainSet
    from ..ops.common import command_t

    cmd = command_t()
    ack = client.check(client.command(cmd.OP_ARM, "arm", expect_gain_set_hash=h,
                                      expect_rig_model_hash=rig), "arm")
    got = bytes(ack.active_gain_hash)
    if got == h:
        return ack
    try:
        client.check(client.command(cmd.OP_DISARM, "disarm"), "disarm")
        disarm = "sent DISARM: disarmed"
    except (Refused, NoAnswer) as exc:
        disarm = f"sent DISARM, which failed ({exc}): disarm by hand"
    raise WrongGainSet(f"arm: the firmware acknowledged the arm but reports gain set "
                       f"{got.hex()[:16]} active, not the expected {h.hex()[:16]}; {disarm}")


def run(args) -> int:
    from ..ops.client import STATE_NAMES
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
    client = open_client(args)
    try:
        ack = arm_checked(client, h, rig)
    finally:
        client.close()
    print(f"arm: ok; state {STATE_NAMES.get(ack.safety_state, ack.safety_state)}, entry "
          f"{ack.active_entry_index}, gains {bytes(ack.active_gain_hash).hex()[:16]}")
    return 0
