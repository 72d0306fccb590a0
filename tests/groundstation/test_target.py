"""aeroctl.target without an emulator: the QEMU command line every QEMU run shares, and the
progress-based wait that bounds a HIL run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from aeroctl import target


def _arg(cmd, flag):
    return [cmd[i + 1] for i, a in enumerate(cmd[:-1]) if a == flag]


def test_qemu_command_boots_the_image_with_exact_time_semihosting_and_a_socket_usart(tmp_path):
    cmd = target.qemu_command("fw.elf", timeout_s=2.5, serial_socket=tmp_path / "u0.sock")
    assert cmd[:4] == ["timeout", "-k", "2", "2.5"]
    assert cmd[4] == "qemu-system-arm" and cmd[-2:] == ["-kernel", "fw.elf"]
    assert _arg(cmd, "-M") == ["netduinoplus2"]
    assert _arg(cmd, "-icount") == ["shift=0,sleep=off"]
    assert _arg(cmd, "-semihosting-config") == ["enable=on,target=native"]
    assert _arg(cmd, "-chardev") == [f"socket,id=u0,path={tmp_path / 'u0.sock'},server=on,wait=on"]
    assert _arg(cmd, "-serial") == ["chardev:u0"]
    assert "-nodefaults" in cmd and "-device" not in cmd and "-plugin" not in cmd


def test_qemu_command_loads_the_key_record_at_the_images_address_and_takes_a_plugin(tmp_path, monkeypatch):
    monkeypatch.setattr(target, "key_record_address", lambda elf: 0x080E0000 if elf == "fw.elf" else None)
    cmd = target.qemu_command(
        "fw.elf", timeout_s=60, serial_file=tmp_path / "out.txt", key_record_file="k.bin", plugin="p.so,a=1"
    )
    assert cmd[3] == "60"
    assert _arg(cmd, "-chardev") == [f"file,id=u0,path={tmp_path / 'out.txt'}"]
    assert _arg(cmd, "-device") == ["loader,file=k.bin,addr=0x80e0000,force-raw=on"]
    assert _arg(cmd, "-plugin") == ["p.so,a=1"]


@pytest.mark.parametrize("serial", [{}, {"serial_socket": "a", "serial_file": "b"}])
def test_qemu_command_wants_exactly_one_usart(serial):
    with pytest.raises(ValueError, match="exactly one"):
        target.qemu_command("fw.elf", timeout_s=1, **serial)


# A child that appends a byte to a file N times, GAP seconds apart, then sleeps HOLD seconds.
WRITER = (
    "import sys, time\n"
    "f = open(sys.argv[1], 'ab', buffering=0)\n"
    "for _ in range(int(sys.argv[2])):\n"
    "    f.write(b'.')\n"
    "    time.sleep(float(sys.argv[3]))\n"
    "time.sleep(float(sys.argv[4]))\n"
)


def _writer(path, n, gap_s, hold_s):
    return subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path), str(n), str(gap_s), str(hold_s)],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.mark.realtime
def test_wait_with_progress_lets_a_run_that_keeps_writing_go_on_past_its_stall_limit(tmp_path):
    log = tmp_path / "log"
    p = _writer(log, 16, 0.25, 0)  # 4 s in all: twice the stall limit
    _, stalled = target.wait_with_progress(p, [log], 2.0)
    assert stalled is None and p.returncode == 0
    assert log.read_bytes() == b"." * 16


@pytest.mark.realtime
def test_wait_with_progress_kills_a_run_that_stands_still(tmp_path):
    log = tmp_path / "log"
    p = _writer(log, 1, 0, 600)
    _, stalled = target.wait_with_progress(p, [log], 0.5)
    assert stalled is not None and stalled >= 0.5
    assert p.returncode == -9  # its process group was killed
    assert log.read_bytes() == b"."
