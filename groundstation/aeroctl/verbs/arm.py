"""``aeroctl arm``: arm the controller, naming the gain set the operator means to fly."""

from __future__ import annotations

from ..errors import UserError
from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("arm", help="arm the controller (signed; the active gain set must match)",
                       description="Arm. The firmware refuses unless its active gain set is the "
                       "one given (--gains FILE or --hash HEX), so nobody flies a set by mistake.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--gains", metavar="FILE", help="gain-set file the firmware must be running")
    g.add_argument("--hash", metavar="HEX", help="its set hash (64 hex digits, as 'aeroctl status' shows)")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.common import run_command

    if args.gains:
        from ..gainset import load_gainset

        h = load_gainset(args.gains).set_hash()
    else:
        try:
            h = bytes.fromhex(args.hash)
        except ValueError:
            h = b""
        if len(h) != 32:
            raise UserError("--hash must be 64 hex digits")
    run_command(args, "OP_ARM", "arm", expect_gain_set_hash=h)
    return 0
