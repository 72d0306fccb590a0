"""The ground station's serial rate follows the board's default (2 Mbaud; 921600 Bd before that, RELIABILITY F6) and
--baud reaches the port; a bad --baud is a one-line usage error."""

from __future__ import annotations

import os
import re
import tty
from argparse import Namespace

from aeroctl.ops.client import DEFAULT_BAUD
from aeroctl.ops.common import open_client
from aeroctl.paths import REPO_ROOT


def test_default_baud_is_the_boards():
    board = (REPO_ROOT / "firmware" / "board" / "board.h").read_text()
    assert int(re.search(r"\.link_baud\s*=\s*(\d+)u", board).group(1)) == DEFAULT_BAUD


def test_baud_reaches_the_port(tmp_path):
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        for baud in (DEFAULT_BAUD, 115200):
            args = Namespace(key_file=None, port=os.ttyname(slave), lcm_url=None, timeout=0.1, retries=0, baud=baud)
            os.environ.pop("AEROCTL_KEY_FILE", None)
            c = open_client(args, required_key=False)
            try:
                assert c.ep.ser.baudrate == baud
            finally:
                c.close()
    finally:
        os.close(master)
        os.close(slave)


def test_bad_baud_is_one_line(cli):
    r = cli("bridge", "--port", "/dev/null", "--baud", "12", ops=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--baud" in r.stderr, r.stderr
