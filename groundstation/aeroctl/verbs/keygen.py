"""``aeroctl keygen``: a fresh rig key file (0600, never overwrites)."""

from __future__ import annotations

from ..errors import UserError
from ..link import KEY_ENV, generate_key_file


def register(sub) -> None:
    p = sub.add_parser(
        "keygen",
        help="write a new random rig key file (mode 0600)",
        description="Write a new 32-byte rig key as hex to FILE with mode 0600; "
        "refuses to overwrite; the folder must exist. Give it to the tools with "
        f"--key-file or ${KEY_ENV}, and to the firmware (protocol/README.md, Keys).",
    )
    p.add_argument("--out", metavar="FILE", required=True, help="key file to create")
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        generate_key_file(args.out)
    except OSError as exc:  # missing folder, no permission, a directory: one line, no traceback
        raise UserError(f"--out {args.out}: cannot create the key file: {exc.strerror}") from None
    print(f"wrote rig key {args.out} (0600); never commit it")
    return 0
