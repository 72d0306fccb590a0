"""``aeroctl disarm``: disarm (also clears a fault once its condition is gone)."""

from __future__ import annotations

from ..ops.common import add_command_verb


def register(sub) -> None:
    add_command_verb(sub, "disarm", "OP_DISARM", help="disarm the controller (signed)",
                     description="Disarm; from fault, this also clears the fault once its "
                     "condition is gone.")
