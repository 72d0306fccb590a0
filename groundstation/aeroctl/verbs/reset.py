"""``aeroctl reset``: clear a latched fault once its condition is gone (signed)

Clear the firmware's latched fault: it goes to disarmed, so a run never needs a firmware
restart. Refused (exit 3) while the condition is still present, with the condition and its value
(e.g. 'stall condition present: pitch 14.1° > 13°'), or while the encoders are unhealthy.
Disarmed or armed, it changes nothing. 4 without an answer.
"""

from __future__ import annotations

from ..ops.common import add_command_verb


def register(sub) -> None:
    add_command_verb(sub, __doc__, "OP_RESET")
