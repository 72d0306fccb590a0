"""``python -m aeroctl.keyrecord KEY_FILE OUT.bin``: the rig key as the STM32 board's flash key
record (sector 11 at 0x080E0000: magic "KEY1", length, key, CRC-32C), for ``make flash-key``."""

from __future__ import annotations

import sys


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
    from .cliutil import tool_main
    from .target import write_key_record_file

    return tool_main(
        argv,
        "python -m aeroctl.keyrecord KEY_FILE OUT.bin",
        (2,),
        lambda key_file, out: print(write_key_record_file(key_file, out)),
        "keyrecord",
    )


if __name__ == "__main__":
    sys.exit(main())
