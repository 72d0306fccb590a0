"""``aeroctl save``: persist the active gain set to the firmware's flash."""

from __future__ import annotations

from ..ops.common import add_link_args


def register(sub) -> None:
    p = sub.add_parser("save", help="save the active gain set to flash (signed; disarmed only)",
                       description="Ask the firmware to write its active gain set to its gain "
                       "storage (A/B slots: a power loss during the save keeps the old set), so it "
                       "boots with it. Exit 3 if the firmware refuses (armed, no storage, or the "
                       "save failed), 4 without an answer.")
    add_link_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..ops.common import run_command

    run_command(args, "OP_SAVE_GAINS", "save")
    return 0
