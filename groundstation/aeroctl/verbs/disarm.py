"""``aeroctl disarm``: disarm (also clears a fault once its condition is gone)."""

from __future__ import annotations

from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("disarm", help="disarm the controller (signed)",
                       description="Disarm; from fault, this also clears the fault once its "
                       "condition is gone.")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.common import run_command

    run_command(args, "OP_DISARM", "disarm")
    return 0
