"""``python -m aeroctl.keyrecord KEY_FILE OUT.bin``: the rig key as the STM32 board's flash key
record (sector 11 at 0x080E0000: magic "KEY1", length, key, CRC-32C), for ``make flash-key``."""

from __future__ import annotations

import sys

from .errors import UserError


def main(argv: list[str] | None = None) -> int:
    """``python -m aeroctl.keyrecord KEY_FILE OUT.bin``: the rig key as the board's key record.

    Parameters
    ----------
    argv : list of str or None
        The two arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0, or 2 with one line on stderr for bad input.
    """
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m aeroctl.keyrecord KEY_FILE OUT.bin", file=sys.stderr)
        return 2
    from .target import write_key_record_file

    try:
        print(write_key_record_file(args[0], args[1]))
    except UserError as exc:
        print(f"keyrecord: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
