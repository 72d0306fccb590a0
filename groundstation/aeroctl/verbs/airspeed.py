"""``aeroctl airspeed V``: set the tunnel airspeed [m/s] (signed)

Send the tunnel airspeed; the firmware selects the schedule entry covering it. Exit 3 if the
firmware refuses it or no entry of the active set covers it, 4 without an answer.
"""

from __future__ import annotations

from ..cliutil import finite_float
from ..errors import UserError
from ..ops.common import link_verb


def register(sub) -> None:
    with link_verb(sub, __doc__, run) as p:
        p.add_argument("speed", metavar="V", type=finite_float, help="airspeed [m/s]")


def run(args) -> int:
    from ..link import wire_const
    from ..ops.client import Refused
    from ..ops.common import run_command

    from ..ops.common import report_ack
    from ..policy import load_policy

    cap = load_policy()["airspeed_max_m_s"]
    if not 0 <= args.speed <= cap:
        raise UserError(f"airspeed must be in [0, {cap:g}] m/s (gains/policy.toml airspeed_max_m_s)")
    what = f"airspeed {args.speed:g} m/s"
    ack = run_command(args, "OP_SELECT_AIRSPEED", what, report=False, airspeed_m_s=args.speed)
    if ack.active_entry_index < 0 and ack.safety_state != wire_const("status_t", "STATE_FAULT"):
        raise Refused(f"airspeed {args.speed:g} m/s is not covered by the active gain set")
    report_ack(args, what, ack, airspeed_m_s=args.speed)
    return 0
