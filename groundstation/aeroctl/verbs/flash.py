"""``aeroctl flash``: write the firmware (and the rig key) to a board through a debug probe

Write the STM32F4 firmware ELF to a board through a debug probe (pyOCD or OpenOCD; the ELF, so
the gain sectors keep their sets) and, with --key-file, the rig key into the board's key record
(flash sector 11): without it the board refuses every signed command. Builds the firmware first
if it is missing. Exit 2 on bad input, 1 when no tool or probe is found or the write fails (one
line from the flashing tool).
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

from ..cliutil import add_verb
from ..errors import UserError
from ..paths import REPO_ROOT

FLASH_SH = REPO_ROOT / "tools" / "flash.sh"


def register(sub) -> None:
    p = add_verb(sub, __doc__)
    p.add_argument("--fixed", action="store_true", help="the fixed-point build (default: float)")
    p.add_argument("--elf", metavar="FILE", help="another ELF to write instead")
    p.add_argument("--key-file", metavar="FILE", help="also write this rig key's record")
    p.add_argument("--no-firmware", action="store_true", help="only write the key record (needs --key-file)")
    p.set_defaults(func=run)


class FlashFailed(UserError):
    """No flashing tool or probe, or the write failed (exit status 1)."""

    exit_code = 1


def _flash(*args: str) -> None:
    r = subprocess.run(["bash", str(FLASH_SH), *args], capture_output=True, text=True)
    out = (r.stdout + r.stderr).strip().splitlines()
    if r.returncode != 0:
        msg = out[-1] if out else f"flash.sh exited {r.returncode}"
        raise FlashFailed(msg.removeprefix("flash: "))
    if out:
        print(out[-1])


def run(args) -> int:
    from ..target import ensure_built, key_record_address, write_key_record_file

    if args.no_firmware and not args.key_file:
        raise UserError("--no-firmware needs --key-file (nothing to write)")
    with tempfile.TemporaryDirectory(prefix="aeroctl-key-") as tmp:  # 0700, removed on any exit
        rec = None
        if args.key_file:  # check the key before touching the board
            rec = write_key_record_file(args.key_file, Path(tmp) / "key_record.bin")
        if args.elf:
            elf = Path(args.elf)
            if not elf.is_file():
                raise UserError(f"--elf {elf}: no such file")
        else:
            elf, _ = ensure_built("fixed" if args.fixed else "float")
        addr = key_record_address(elf) if rec is not None else None  # the image's own key record
        if not args.no_firmware:
            _flash(str(elf))
        if rec is not None:
            _flash("--at", f"{addr:#010X}".replace("0X", "0x"), str(rec))
    return 0
