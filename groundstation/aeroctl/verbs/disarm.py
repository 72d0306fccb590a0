"""``aeroctl disarm``: disarm the controller (signed)

Disarm; from fault, this also clears the fault once its condition is gone.
"""

from __future__ import annotations

from ..ops.common import add_command_verb


def register(sub) -> None:
    add_command_verb(sub, __doc__, "OP_DISARM")
