"""``aeroctl save``: save the active gain set to flash (signed; disarmed only)

Ask the firmware to write its active gain set to its gain storage (A/B slots: a power loss
during the save keeps the old set), so it boots with it. Exit 3 if the firmware refuses (armed,
no storage, or the save failed), 4 without an answer.
"""

from __future__ import annotations

from ..ops.common import add_command_verb


def register(sub) -> None:
    add_command_verb(sub, __doc__, "OP_SAVE_GAINS")
