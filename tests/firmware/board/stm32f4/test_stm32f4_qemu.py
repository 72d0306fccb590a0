"""QEMU smoke tests of the STM32F4 board: boot the self-test image on netduinoplus2, talk to it over USART1."""

import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from aeroctl.target import qemu_command

pytestmark = pytest.mark.qemu


ROOT = Path(__file__).resolve().parents[4]
F4_BUILD = ROOT / "build" / "stm32f4"
SELFTEST_ELF = F4_BUILD / "selftest.elf"
FIRMWARE_ELF = F4_BUILD / "firmware.elf"
QEMU_TIMEOUT_S = 60  # outer guard only; a normal run takes well under a second

# Values the board must compute (board.h defaults; TIM2 runs at 84 MHz, no prescaler).
TIM2_HZ = 84_000_000
NEUTRAL_NS = 1_500_000
PULSE_MIN_NS, PULSE_MAX_NS = 1_180_000, 1_820_000


def ticks_of(pulse_ns):
    return (pulse_ns * TIM2_HZ + 500_000_000) // 1_000_000_000


class Target:
    """One emulated board: QEMU with USART1 on a UNIX socket (server, waits for us)."""

    def __init__(self, elf, timeout_s=QEMU_TIMEOUT_S):
        assert elf.is_file(), f"{elf} missing: make test builds it"
        assert shutil.which("qemu-system-arm"), "qemu-system-arm not installed"
        self.dir = tempfile.mkdtemp(prefix="f4q")  # short path: UNIX socket names are limited
        path = os.path.join(self.dir, "u0.sock")
        self.proc = subprocess.Popen(
            qemu_command(elf, timeout_s=timeout_s, serial_socket=path),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        deadline = time.monotonic() + 20
        while True:
            try:
                self.sock.connect(path)
                break
            except (FileNotFoundError, ConnectionRefusedError):
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"qemu did not open {path}: {self.proc.stderr.read()!r}")
                time.sleep(0.01)
        self.sock.settimeout(20)
        self.buf = b""

    def read_exact(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError(f"link closed, have {self.buf!r}")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def readline(self):
        while b"\n" not in self.buf:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError(f"link closed, have {self.buf!r}")
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode()

    def cmd(self, text):
        self.sock.sendall(text.encode() + b"\n")
        return self.readline()

    def boot(self):
        info = self.readline()
        assert self.readline() == "aeroctl-selftest ready"
        return info

    def finish(self, text):
        """Send a command that ends the run; return (exit status, remaining link output)."""
        self.sock.sendall(text.encode() + b"\n")
        rest = self.buf
        while True:
            try:
                chunk = self.sock.recv(65536)
            except OSError:
                break
            if not chunk:
                break
            rest += chunk
        rc = self.proc.wait(timeout=QEMU_TIMEOUT_S)
        return rc, rest.decode(errors="replace")

    def close(self):
        self.sock.close()
        if self.proc.poll() is None:
            # Kill the whole session: killing only `timeout` would orphan QEMU, which then
            # spins with nobody on its socket.
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
        self.proc.stderr.close()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def target():
    t = Target(SELFTEST_ELF)
    yield t
    t.close()


def kv(line):
    return dict(re.findall(r"(\w+)=(-?\w+)", line))


def test_boot_reports_emulation_and_ram_gain_slots_then_test_end_exits_zero(target):
    info = kv(target.boot())
    assert info == {"emulated": "1", "gain": "ram", "clock_hz": "168000000", "slot_bytes": "16384"}
    assert target.cmd("ping") == "pong"
    assert target.cmd("bogus").startswith("err unknown command")
    rc, rest = target.finish("exit 0")
    assert rc == 0, rest


def test_exit_code_passes_through_semihosting(target):
    target.boot()
    rc, _ = target.finish("exit 7")
    assert rc == 7


def test_servo_pulse_converts_to_timer_ticks_and_is_clamped(target):
    target.boot()
    r = kv(target.cmd("servo 0"))  # boot state is neutral; 0 clamps up to the minimum
    assert r == {"rc": "1", "ccr": str(ticks_of(PULSE_MIN_NS)), "period": str(TIM2_HZ // 50)}
    r = kv(target.cmd("servo 1600160"))  # a 0.016 deg step above 1600 us: sub-µs resolution
    assert r["rc"] == "0" and int(r["ccr"]) == ticks_of(1_600_160) == 134413
    r = kv(target.cmd("servo 9000000"))
    assert r["rc"] == "1" and int(r["ccr"]) == ticks_of(PULSE_MAX_NS)


@pytest.mark.parametrize("hz,rc", [(50, 0), (333, 0), (200, 0), (49, -1), (334, -1)])
def test_pwm_frame_rate_accepts_50_to_333_hz_only(target, hz, rc):
    target.boot()
    r = kv(target.cmd(f"frame {hz}"))
    assert int(r["rc"]) == rc
    expect_hz = hz if rc == 0 else 50
    assert int(r["period"]) == TIM2_HZ // expect_hz


def test_tick_runs_at_1khz_in_emulated_time(target):
    target.boot()
    r = kv(target.cmd("tick 250"))
    # icount makes emulated time exact; allow one tick of phase between start and end.
    assert r["n"] == "250" and r["missed"] == "0"
    assert abs(int(r["us"]) - 250_000) <= 1000


def test_gain_slots_erase_write_read_and_refuse_unerased_or_out_of_range(target):
    target.boot()
    size = 16384
    assert target.cmd("gread 1 0 8") == "gread rc=0 " + "ff" * 8
    assert target.cmd("gwrite 1 100 00a55aff") == "gwrite rc=0"
    assert target.cmd("gread 1 98 8") == "gread rc=0 ffff00a55affffff"
    assert target.cmd("gread 0 100 4") == "gread rc=0 ffffffff"  # slots are independent
    assert target.cmd("gwrite 1 101 00") == "gwrite rc=-2"  # BOARD_ERR_NOT_ERASED
    assert target.cmd(f"gwrite 1 {size - 1} 0102") == "gwrite rc=-1"  # past the end
    assert target.cmd(f"gread 0 {size - 4} 4") == "gread rc=0 ffffffff"
    assert target.cmd(f"gread 0 {size - 3} 4") == "gread rc=-1 "
    assert target.cmd("gerase 2") == "gerase rc=-1"
    assert target.cmd("gerase 1") == "gerase rc=0"
    assert target.cmd("gread 1 98 8") == "gread rc=0 " + "ff" * 8
    rc, _ = target.finish("exit 0")
    assert rc == 0


def test_link_echo_is_8bit_clean_through_the_rings_without_loss(target):
    target.boot()
    # Every byte value, QEMU's quit pair 0x01 'x', and more than both rings hold together.
    payload = bytes(range(256)) * 20 + b"\x01x\x00\x00\xff" * 50
    target.sock.sendall(f"echo {len(payload)}\n".encode())
    target.sock.sendall(payload)
    assert target.read_exact(len(payload)) == payload
    assert target.readline() == "echo done"
    assert target.cmd("dropped") == "dropped 0"
    assert target.cmd("ping") == "pong"


def test_hardfault_leaves_servo_neutral_and_exits_nonzero(target):
    target.boot()
    assert kv(target.cmd("servo 1700000"))["ccr"] == str(ticks_of(1_700_000))
    rc, rest = target.finish("fault")
    assert rc == 3, rest  # BOARD_EXIT_HARDFAULT
    m = re.search(
        r"HARDFAULT pc=([0-9a-f]{8}) cfsr=([0-9a-f]{8}) hfsr=([0-9a-f]{8}) "
        r"ccr1=([0-9a-f]{8})",
        rest,
    )
    assert m, rest
    assert int(m.group(4), 16) == ticks_of(NEUTRAL_NS)
    assert int(m.group(2), 16) & (1 << 16)  # UFSR.UNDEFINSTR: the UDF we executed
    assert int(m.group(1), 16) >= 0x0800C000  # faulting pc lies in the code sectors


def test_fatal_reports_reason_and_exits_with_fatal_code(target):
    target.boot()
    rc, rest = target.finish("fatal")
    assert rc == 2 and "FATAL selftest" in rest


FIRMWARE_ELF_FIXED = F4_BUILD / "firmware-fixed.elf"


@pytest.mark.parametrize("elf", [FIRMWARE_ELF, FIRMWARE_ELF_FIXED], ids=["float", "fixed"])
def test_product_image_runs_app_ticks_without_fault_or_exit(elf):
    # Until the core's link layer lands the product image is silent on the link, so all we
    # can see is that it neither faults (exit 3, HARDFAULT line) nor exits: the outer
    # timeout (124) must be what ends it. Emulated time runs far ahead of the wall clock.
    t = Target(elf, timeout_s=2)
    try:
        t.sock.settimeout(5)
        out = b""
        while True:
            try:
                chunk = t.sock.recv(4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
        rc = t.proc.wait(timeout=10)
    finally:
        t.close()
    assert rc == 124, (rc, out)
    assert b"HARDFAULT" not in out and b"FATAL" not in out


@pytest.mark.parametrize(
    "elf", [FIRMWARE_ELF, FIRMWARE_ELF_FIXED, SELFTEST_ELF], ids=["firmware", "firmware-fixed", "selftest"]
)
def test_image_links_no_heap_and_keeps_gain_sectors_free(elf):
    assert elf.is_file(), f"{elf} missing"
    syms = subprocess.run(["arm-none-eabi-nm", str(elf)], check=True, capture_output=True, text=True).stdout
    names = {line.split()[-1] for line in syms.splitlines() if line.strip()}
    assert not names & {"malloc", "free", "_malloc_r", "_free_r", "_sbrk", "_sbrk_r"}
    heads = subprocess.run(["arm-none-eabi-objdump", "-h", str(elf)], check=True, capture_output=True, text=True).stdout
    for m in re.finditer(r"^\s*\d+\s+(\S+)\s+([0-9a-f]+)\s+[0-9a-f]+\s+([0-9a-f]+)", heads, re.M):
        name, size, lma = m.group(1), int(m.group(2), 16), int(m.group(3), 16)
        if size and 0x08000000 <= lma < 0x08100000:
            # nothing may be loaded into flash sectors 1-3 (gain slots, replay region:
            # 0x08004000-0x0800FFFF)
            assert lma + size <= 0x08004000 or lma >= 0x08010000, name
