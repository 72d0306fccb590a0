"""``aeroctl reset``: clear a latched fault once its condition is gone (signed)."""

from __future__ import annotations

from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("reset", help="clear a latched fault once its condition is gone (signed)",
                       description="Clear the firmware's latched fault: it goes to disarmed, so "
                       "a run never needs a firmware restart. Refused (exit 3) while the "
                       "condition is still present, with the condition and its value (e.g. "
                       "'stall condition present: pitch 14.1° > 13°'), or while the encoders are "
                       "unhealthy. Disarmed or armed, it changes nothing. 4 without an answer.")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.common import run_command

    run_command(args, "OP_RESET", "reset")
    return 0
