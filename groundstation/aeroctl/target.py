"""Scenarios on the real ARM binary: the STM32F4 ELF in QEMU, the plant in the plant server.

:func:`run_qemu_scenario` is the ``--target qemu`` twin of :func:`aeroctl.simrun.run_scenario`:

* builds what is missing (``make firmware plant-server``);
* generates a throwaway link key for the run and writes it as the firmware's flash key record
  (sector 11, ``firmware/board/stm32f4/README.md`` "Link key"), which QEMU's generic loader
  places into the emulated flash; the key never leaves the run's temporary folder;
* boots the ELF with :func:`qemu_command` (``qemu-system-arm -M netduinoplus2 -icount
  shift=0,sleep=off`` under ``timeout``; the process group is killed on every exit path), USART1
  on a UNIX socket;
* runs ``build/host/plant_server`` on that socket in lockstep. The link is multiplexed by
  channel: the plant server also carries the operator's frames, signed here and injected
  before the sensor frame of the tick they belong to, so every command lands on an exact
  tick. The schedule is the host runner's (``firmware/board/host/main_sim.c``): gain entries
  one per tick from tick 0, commit, airspeed, a heartbeat every 0.1 s, the hand pre-roll of
  0.5 s, ARM at the release; then ``OP_TEST_END`` on the last tick (semihosting exit 0);
* bounds the run by its progress, not by its length: the plant server names a firmware that
  stops answering (it waits at most ``--reply-timeout-ms`` from the firmware's last progress),
  and a run whose plant log and downlink capture both stop growing for :data:`STALL_S` is
  killed (a wedged plant server or emulator);
* writes ``run.bin`` with the host runner's columns: the plant's true state from the plant
  server's log, the rest from the firmware's telemetry frames (decimation 10 in HIL mode).
  ``flap_fb_rad``/``flap_exc_rad`` are not in ``telemetry_t`` (NaN), ``entry`` is -1 and
  ``glitches_total`` 0 (meta ``not_on_wire`` lists them).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from .analysis import classify
from .errors import UserError
from .gainset import load_gainset
from .paths import BUILD_DIR, REPO_ROOT
from .runfile import Run, read_run, write_run
from .simrun import Scenario, plant_options, runner_columns

ELFS = {"float": BUILD_DIR / "stm32f4" / "firmware.elf", "fixed": BUILD_DIR / "stm32f4" / "firmware-fixed.elf"}
PLANT_SERVER = BUILD_DIR / "host" / "plant_server"
KEY_RECORD_MAGIC = 0x3159454B  # "KEY1"
HIL_DECIMATION = 10  # main.c HIL_TELEMETRY_DECIMATION
PREROLL_S = 1.5  # the host runner's default pre-roll (main_sim.c)
QEMU_EXIT = {
    0: "ok",
    1: "self-test or test command failed",
    2: "firmware fatal error",
    3: "HardFault",
    124: "timed out",
    -9: "killed: the plant server had given up on it",
}
SERVER_EXIT = {1: "usage", 2: "setup", 3: "missing or late reply", 4: "tick mismatch", 5: "link I/O"}
NOT_ON_WIRE = ["flap_fb_rad", "flap_exc_rad", "entry", "glitches_total"]
QEMU_MACHINE = "netduinoplus2"  # an STM32F405 board model of QEMU's
REPLY_TIMEOUT_MS = 10_000  # the plant server's limit from the firmware's last progress to its reply
CONNECT_TIMEOUT_MS = 20_000  # ... and for the emulated firmware's ready frame
# A HIL run whose plant log and downlink capture both stand still this long is killed. Far above
# the plant server's own limits, so a firmware that stops answering is named by the server (the
# tick it missed); this catches a wedged server or emulator.
STALL_S = 120.0
# The emulator's own limit, only for an emulator left behind by a killed caller: 20 times the
# host time per tick measured at load 11 on 2 cores (8-9.4 ms).
ORPHAN_S_PER_TICK = 0.2
# The plant server's words for a guest that took all of a tick's bytes and sent nothing back.
SILENT_HANG = "0 bytes from the firmware since it was sent"
HANG_RERUNS = 1  # reruns of the same inputs after such a hang (each one recorded in "hangs")
# Registers read after a hang: USART1 SR/DR/BRR/CR1, NVIC ISPR0-2 and IABR0-2 (pending and
# active IRQs), SCB ICSR (VECTPENDING, ISRPENDING, VECTACTIVE).
_HANG_WORDS = [(0x40011000, 4), (0xE000E200, 3), (0xE000E300, 3), (0xE000ED04, 1)]
_HANG_SYMBOLS = ["board_state", "r.0"]  # the board (rings, drop counter) and main.c's HIL router


def _names(prefix: str) -> dict:
    """``{"0": name, ...}`` of a wire enum of status_t (protocol/status_t.lcm), as the runner's meta."""
    from .link import wire_names

    return {str(k): v for k, v in sorted(wire_names("status_t", prefix).items())}


def _op(name: str) -> int:
    """``command_t.OP_<name>`` (protocol/command_t.lcm)."""
    from .link import wire_const

    return wire_const("command_t", f"OP_{name}")


def _torn_inject(src: Path, dst: Path, tick: int) -> Path:
    """``src`` (inject records ``{u32 tick, u32 len, bytes}``, ticks ascending) with a torn frame
    (a COBS code byte and two data bytes, no delimiter) as the last record of ``tick``."""
    data = src.read_bytes()
    out, at, placed = bytearray(), 0, False
    torn = struct.pack("<II", tick, 3) + bytes([5, 1, 2])
    while at < len(data):
        t, n = struct.unpack_from("<II", data, at)
        if t > tick and not placed:
            out += torn
            placed = True
        out += data[at : at + 8 + n]
        at += 8 + n
    if not placed:
        out += torn
    dst.write_bytes(bytes(out))
    return dst


def guest_state(sock: str | Path, elf: str | Path) -> str:
    """What a hung emulated firmware is doing, read over QEMU's monitor socket.

    Parameters
    ----------
    sock : str or Path
        The monitor's UNIX socket (:func:`qemu_command` ``monitor_socket``).
    elf : str or Path
        The image QEMU runs (its symbols name the program counter's function and locate the
        board's state and the HIL router).

    Returns
    -------
    str
        A summary line (the program counter and its function, USART1's status and control
        registers, the pending IRQs, ICSR), then the monitor's answers, raw (registers, those
        registers, the board's and the HIL router's memory). A monitor that does not answer
        gives one line that says so; this never raises.
    """
    import socket as _socket

    syms = []
    try:
        r = subprocess.run(["arm-none-eabi-nm", "-n", "-S", str(elf)], capture_output=True, text=True, timeout=30)
        for line in r.stdout.splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[2] in "tTbBdD":
                syms.append((int(parts[0], 16), int(parts[1], 16), parts[3]))
    except (OSError, subprocess.SubprocessError, ValueError):
        pass
    cmds = ["info registers"] + [f"xp /{n}wx {a:#x}" for a, n in _HANG_WORDS]
    cmds += [f"xp /{min(max(size // 4, 1), 512)}wx {a:#x}" for a, size, name in syms if name in _HANG_SYMBOLS]
    answers = b""
    try:
        with _socket.socket(_socket.AF_UNIX) as m:
            m.settimeout(2.0)
            m.connect(str(sock))
            for c in cmds:
                m.sendall(c.encode() + b"\n")
                end = time.monotonic() + 5.0
                while time.monotonic() < end and not answers.endswith(b"(qemu) "):
                    try:
                        d = m.recv(65536)
                    except _socket.timeout:
                        break
                    if not d:
                        break
                    answers += d
                answers += b"\n"
    except OSError as e:
        return f"the QEMU monitor did not answer ({e})"
    text = re.sub(r"\x1b\[[0-9;]*[A-Za-z]|\r", "", answers.decode("latin-1"))
    m_pc = re.search(r"R15=([0-9a-f]{8})", text)
    pc = int(m_pc.group(1), 16) if m_pc else None
    where = next((name for a, size, name in syms if pc is not None and a <= pc < a + size), "?")
    words = {}
    for m_l in re.finditer(r"^([0-9a-f]{16}): ((?:0x[0-9a-f]{8} ?)+)$", text, re.M):
        for i, w in enumerate(m_l.group(2).split()):
            words[int(m_l.group(1), 16) + 4 * i] = w[2:]
    head = f"pc={pc:#010x} in {where}" if pc is not None else "pc unknown"
    summary = (
        f"{head}, USART1 SR={words.get(0x40011000, '?')} CR1={words.get(0x4001100C, '?')}, "
        f"ISPR1={words.get(0xE000E204, '?')}, ICSR={words.get(0xE000ED04, '?')}"
    )
    return summary + "\n" + text


def key_record_address(elf: str | Path) -> int:
    """Where the firmware ``elf`` looks for its key record.

    Its ``_key_record`` symbol (the board's linker script places it, flash sector 11 on the
    F405), so the address lives in one place and every tool takes it from the image it writes
    or boots.

    Parameters
    ----------
    elf : str or Path
        An aeroctl STM32 firmware image.

    Returns
    -------
    int
        The record's flash address; a :class:`UserError` when the image has no such symbol.
    """
    try:
        r = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True)
    except FileNotFoundError:
        raise UserError("arm-none-eabi-nm is not installed (tools/setup.sh)") from None
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == "_key_record":
            return int(parts[0], 16)
    raise UserError(f"{elf}: no _key_record symbol (not an aeroctl STM32 firmware image?)")


def key_record(key: bytes) -> bytes:
    """The firmware's flash key record: magic, length, key, CRC-32C of the first 40 bytes.

    Parameters
    ----------
    key : bytes
        The rig key the record stores (32 bytes).

    Returns
    -------
    bytes
        The 44-byte record.
    """
    from .link import crc32c

    body = struct.pack("<II", KEY_RECORD_MAGIC, len(key)) + key
    return body + struct.pack("<I", crc32c(body))


def write_key_record_file(key_file: str | Path, out: str | Path) -> Path:
    """The key record of ``key_file`` as a raw image for flash sector 11 (``make flash-key``).

    Parameters
    ----------
    key_file : str or Path
        The rig key file.
    out : str or Path
        The image to write (its folder is created).

    Returns
    -------
    Path
        ``out``.
    """
    from .link import load_key

    rec = key_record(load_key(key_file))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    # the record holds the raw key: owner-only from its creation, and no temporary left behind
    try:
        tmp.unlink(missing_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(rec)
        tmp.replace(out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"{out}: cannot write the key record: {exc.strerror}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def qemu_command(
    elf: str | Path,
    *,
    timeout_s: float,
    serial_socket: str | Path | None = None,
    serial_file: str | Path | None = None,
    key_record_file: str | Path | None = None,
    plugin: str | None = None,
    monitor_socket: str | Path | None = None,
) -> list[str]:
    """The command line that boots an STM32F4 image on QEMU's emulated board.

    ``qemu-system-arm -M netduinoplus2`` with exact emulated time (``-icount shift=0,sleep=off``:
    one instruction a nanosecond, idle time skipped), semihosting (the firmware's exit status
    is QEMU's), no default devices, USART1 on a chardev, under ``timeout`` (TERM at
    ``timeout_s``, KILL 2 s later: exit 124 or 137).

    Parameters
    ----------
    elf : str or Path
        The image (``-kernel``).
    timeout_s : float
        Host seconds before ``timeout`` ends the emulator.
    serial_socket : str or Path or None
        USART1 on this UNIX socket; QEMU listens and waits for one peer before it starts.
    serial_file : str or Path or None
        USART1's output into this file instead (exactly one of the two).
    key_record_file : str or Path or None
        A key record (:func:`key_record`) that QEMU's generic loader places at the image's
        key-record address (:func:`key_record_address`).
    plugin : str or None
        A TCG plugin argument (``path,arg=value,...``).
    monitor_socket : str or Path or None
        QEMU's monitor on this UNIX socket (QEMU listens, does not wait): read after a hang
        (:func:`guest_state`). None: no monitor.

    Returns
    -------
    list of str
        The argument vector.
    """
    if (serial_socket is None) == (serial_file is None):
        raise ValueError("qemu_command: give exactly one of serial_socket and serial_file")
    chardev = (
        f"socket,id=u0,path={serial_socket},server=on,wait=on"
        if serial_socket is not None
        else f"file,id=u0,path={serial_file}"
    )
    cmd = ["timeout", "-k", "2", f"{timeout_s:g}", "qemu-system-arm", "-M", QEMU_MACHINE]
    monitor = f"unix:{monitor_socket},server=on,wait=off" if monitor_socket is not None else "none"
    cmd += ["-display", "none", "-monitor", monitor, "-nodefaults"]
    cmd += ["-semihosting-config", "enable=on,target=native", "-icount", "shift=0,sleep=off"]
    cmd += ["-chardev", chardev, "-serial", "chardev:u0"]
    if key_record_file is not None:
        addr = key_record_address(elf)
        cmd += ["-device", f"loader,file={key_record_file},addr={addr:#x},force-raw=on"]
    if plugin is not None:
        cmd += ["-plugin", plugin]
    return cmd + ["-kernel", str(elf)]


def ensure_built(numeric: str) -> tuple[Path, Path]:
    """Build the STM32 firmware and the plant server with make if either is missing.

    Parameters
    ----------
    numeric : str
        ``"float"`` or ``"fixed"``: which firmware image.

    Returns
    -------
    elf : Path
        The firmware image.
    plant_server : Path
        The plant server executable.
    """
    elf = ELFS[numeric]
    if not (elf.exists() and PLANT_SERVER.exists()):
        r = subprocess.run(
            ["make", "-s", "-C", str(REPO_ROOT), "firmware", "plant-server"], capture_output=True, text=True
        )
        if r.returncode != 0 or not elf.exists() or not PLANT_SERVER.exists():
            tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["(no output)"]
            raise UserError(f"could not build the firmware or the plant server: {tail[0]}")
    return elf, PLANT_SERVER


# The emulated board's replay region is RAM, erased at every start: its first boot is boot 1
# (firmware/core/replay_store.h, replay_store_boot), which the pre-signed heartbeats echo.
EMULATED_BOOT_ID = 1


class _Operator:
    """Signed frames for the inject file, keyed by tick (the host runner's order in a tick)."""

    def __init__(self, key: bytes):
        from .link import Signer, load_channels

        self.table = load_channels()
        self.signer = Signer(key, start=1)
        self.frames: dict[int, list[bytes]] = {}
        self.seq = 0

    def add(self, tick: int, channel: str, msg, signer=None) -> int:
        self.seq += 1
        msg.seq = self.seq
        msg.utime = tick * 1000
        self.frames.setdefault(tick, []).append((channel, msg, signer or self.signer))
        return self.seq

    def command(self, tick: int, op: int, signer=None, **fields) -> int:
        from .link import make_command

        return self.add(tick, "AEROCTL_COMMAND", make_command(op, 0, utime=0, **fields), signer)

    def write(self, path: Path) -> None:
        """Sign in sending order (the firmware refuses a counter that does not increase). A gain
        entry goes last in its tick: the link decodes nothing after it until the next tick."""
        from .link import encode_frame

        with open(path, "wb") as f:
            for tick in sorted(self.frames):
                # a heartbeat first (the firmware takes its time from it and no other signed
                # frame before), a gain entry last
                frames = sorted(
                    self.frames[tick],
                    key=lambda f: (f[0] != "AEROCTL_GS_HEARTBEAT", f[0] == "AEROCTL_GAIN_ENTRY"),
                )
                data = b"".join(encode_frame(self.table.get(ch), m, sg) for ch, m, sg in frames)
                f.write(struct.pack("<II", tick, len(data)) + data)


def _refuse_unsupported(sc: Scenario) -> None:
    if sc.speed_mps is None:
        raise UserError(f"scenario {sc.name}: --target qemu needs a constant speed_mps (no profile)")
    if sc.faults:
        raise UserError(f"scenario {sc.name}: --target qemu runs no fault injection ({sorted(sc.faults)})")
    if any(sc.noise_counts):
        raise UserError(f"scenario {sc.name}: --target qemu has no encoder noise")
    if sc.push:
        raise UserError(f"scenario {sc.name}: --target qemu has no hand (--push): use the host target")


def _kill_group(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


def _sizes(paths: list[Path]) -> list[int]:
    return [p.stat().st_size if p.exists() else -1 for p in paths]


def _ticks_logged(csv: Path) -> int:
    try:
        with open(csv, "rb") as f:
            return max(0, sum(1 for _ in f) - 1)
    except OSError:
        return 0


def wait_with_progress(
    proc: subprocess.Popen, watch: list[Path], stall_s: float, poll_s: float = 0.5
) -> tuple[str | None, float | None]:
    """Wait for ``proc`` as long as it makes progress: one of the files ``watch`` grows.

    Parameters
    ----------
    proc : subprocess.Popen
        The process (its stdout/stderr pipes, if any, are read meanwhile).
    watch : list of Path
        Files the process writes as it goes; a file that does not exist yet counts as size -1.
    stall_s : float
        Host seconds without any of them changing size after which ``proc``'s process group
        is killed.
    poll_s : float
        How often the sizes are looked at.

    Returns
    -------
    stderr : str or None
        What the process wrote to its stderr pipe.
    stalled_s : float or None
        None when the process ended by itself, else how long it had stood still when killed.
    """
    sizes, last = _sizes(watch), time.monotonic()
    while True:
        try:
            return proc.communicate(timeout=poll_s)[1], None
        except subprocess.TimeoutExpired:
            pass
        now, cur = time.monotonic(), _sizes(watch)
        if cur != sizes:
            sizes, last = cur, now
        elif now - last >= stall_s:
            _kill_group(proc)
            return proc.communicate()[1], now - last


def run_qemu_scenario(
    sc: Scenario,
    out_dir: str | Path,
    *,
    forged: list | None = None,
    timeout_s: float | None = None,
    reply_timeout_ms: int = REPLY_TIMEOUT_MS,
    tear_first_run_at: int | None = None,
) -> tuple[Run, dict]:
    """Run ``sc`` on the emulated STM32F4 into ``out_dir`` (run.bin, plant.csv, downlink.bin).

    Parameters
    ----------
    sc : Scenario
        The scenario (no fault injection: the plant server has none).
    out_dir : str or Path
        The run folder (created).
    forged : list of (float, str) or None
        ``[(t_s, op_name), ...]`` commands signed with a wrong key, injected at those times
        after the release; the firmware must refuse them (counted as auth failures).
    timeout_s : float or None
        Host seconds the whole emulation may take. Default: no fixed limit; the run ends when
        the plant server and the firmware stop making progress (see the module's notes), and
        an emulator left behind by a killed caller ends after :data:`ORPHAN_S_PER_TICK` a tick.
    reply_timeout_ms : int
        Host milliseconds the plant server waits for a tick's reply once the guest has taken
        the tick's bytes (``--reply-timeout-ms``).
    tear_first_run_at : int or None
        For the tests of the hang handling: the first emulation gets a torn frame (a frame
        start without its delimiter) just before the sensor frame of this tick, so the guest
        never sees that tick and stays silent; the rerun gets the clean inputs.

    A guest that takes every byte of a tick and answers nothing (the plant server's "0 bytes
    from the firmware") is read over QEMU's monitor before it is killed (``qemu-hang-N.txt``
    in ``out_dir``: program counter, USART1, NVIC, the board's rings and the HIL router, see
    :func:`guest_state`) and the same inputs are run once more (:data:`HANG_RERUNS`);
    ``result["target"]["hangs"]`` lists each such hang. A hang on the last run is an error
    naming the files.

    Returns
    -------
    run : Run
        The run file, with the host runner's columns (:func:`aeroctl.simrun.runner_columns`).
    result : dict
        :func:`classify`'s keys, the keys ``run_scenario`` adds, and ``target`` details (exit
        codes, counters, acks, host seconds).
    """
    sc.validate()
    _refuse_unsupported(sc)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    elf, server = ensure_built(sc.numeric)
    if shutil.which("qemu-system-arm") is None:
        raise UserError("qemu-system-arm is not installed (tools/setup.sh)")
    tick_hz = sc.tick_hz
    if abs(tick_hz - 1000.0) > 1e-9:
        raise UserError(f"scenario {sc.name}: the F4 firmware ticks at 1000 Hz, scenario asks {tick_hz} Hz")
    pre = int(round(PREROLL_S * tick_hz))
    total = pre + int(round(sc.duration_s * tick_hz))
    gs = None
    if not sc.open_loop:
        gs = load_gainset(sc.gains)
        if abs(gs.tick_hz - tick_hz) > 1e-9:
            raise UserError(f"gain set {sc.gains} was designed for {gs.tick_hz} Hz, scenario ticks at {tick_hz} Hz")

    from .link import FrameDecoder, Signer, new_message

    tmp = Path(tempfile.mkdtemp(prefix="aq"))  # short: UNIX socket paths are limited
    qemu = srv = None
    try:
        key = os.urandom(32)
        (tmp / "keyrec.bin").write_bytes(key_record(key))
        op = _Operator(key)
        # the host runner's schedule (main_sim.c), tick k = its loop index k
        if gs is not None:
            from .ops.upload import gain_entry_messages, set_rig_hash

            entries = gain_entry_messages(gs)
            for i, m in enumerate(entries):
                op.add(i, "AEROCTL_GAIN_ENTRY", m)
            op.command(len(entries), _op("COMMIT_GAINS"), expect_rig_model_hash=set_rig_hash(gs))
        op.command(0, _op("SELECT_AIRSPEED"), airspeed_m_s=float(sc.speed_mps))
        hb_every = int(round(0.1 * tick_hz))
        for k in range(0, total, hb_every):
            hb = new_message("gs_heartbeat_t")
            hb.boot_id = EMULATED_BOOT_ID
            op.add(k, "AEROCTL_GS_HEARTBEAT", hb)
        if gs is not None:
            # as the host runner (main_sim.c): ARM_ON_RELEASE a quarter into the pre-roll (the
            # firmware arms itself at the release), or a plain ARM at --arm-at
            if sc.arm_at_s is None and (sc.ic_h_m or sc.ic_alpha_rad):
                op.command(pre // 4, _op("ARM_ON_RELEASE"), expect_gain_set_hash=gs.set_hash())
            else:
                t_arm = sc.arm_at_s if sc.arm_at_s is not None else 0.0
                op.command(pre + int(round(t_arm * tick_hz)), _op("ARM"), expect_gain_set_hash=gs.set_hash())
        forged_seqs = []
        if forged:
            bad = Signer(os.urandom(32), start=1 << 40)
            for t_s, name in forged:
                k = pre + int(round(t_s * tick_hz))
                if not 0 <= k < total - 1:
                    raise UserError(f"forged command at {t_s} s is outside the run")
                forged_seqs.append(op.command(k, _op(name), signer=bad))
        # the firmware ends only disarmed (OP_TEST_END while armed is refused): DISARM first,
        # in the same last tick
        op.command(total - 1, _op("DISARM"))
        end_seq = op.command(total - 1, _op("TEST_END"), entry_index=0)
        op.write(tmp / "inject.bin")
        injects = [tmp / "inject.bin"]
        if tear_first_run_at is not None:
            injects.insert(0, _torn_inject(tmp / "inject.bin", tmp / "inject-torn.bin", tear_first_run_at))

        sock = tmp / "u0.sock"
        orphan_s = 60.0 + ORPHAN_S_PER_TICK * total
        qcmd = qemu_command(
            elf,
            timeout_s=timeout_s if timeout_s is not None else orphan_s,
            serial_socket=sock,
            key_record_file=tmp / "keyrec.bin",
            monitor_socket=tmp / "mon.sock",
        )
        scmd = [
            str(server),
            "--model",
            sc.model,
            "--connect",
            str(sock),
            "--airspeed",
            repr(float(sc.speed_mps)),
            "--ticks",
            str(total),
            "--preroll-ticks",
            str(pre),
            *plant_options(sc),
            "--log",
            str(out / "plant.csv"),
            "--downlink",
            str(out / "downlink.bin"),
            "--inject",
            str(tmp / "inject.bin"),
            "--reply-timeout-ms",
            str(int(reply_timeout_ms)),
            "--connect-timeout-ms",
            str(CONNECT_TIMEOUT_MS),
        ]
        hangs = []
        for attempt in range(1 + HANG_RERUNS):
            scmd[scmd.index("--inject") + 1] = str(injects[min(attempt, len(injects) - 1)])
            t0 = time.monotonic()
            qemu = subprocess.Popen(qcmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
            srv = subprocess.Popen(
                scmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, text=True
            )
            if timeout_s is not None:
                stall = max(0.0, timeout_s + 5 - (time.monotonic() - t0))
                srv_err, stalled = wait_with_progress(srv, [], stall)
            else:
                srv_err, stalled = wait_with_progress(srv, [out / "plant.csv", out / "downlink.bin"], STALL_S)
            last_line = ([ln for ln in (srv_err or "").splitlines() if ln.strip()] or [""])[-1]
            silent = stalled is None and srv.returncode == 3 and qemu.poll() is None and SILENT_HANG in last_line
            if silent:
                # the guest took every byte of the tick and answered nothing: record where it
                # stands before it is killed, then run the same inputs once more (the emulation
                # is deterministic, so a rerun that completes gives the run's one result)
                state = guest_state(tmp / "mon.sock", elf)
                (out / f"qemu-hang-{attempt + 1}.txt").write_text(last_line + "\n" + state)
                hangs.append(f"{last_line.split(': ', 1)[-1]}; guest: {state.splitlines()[0]}")
                _kill_group(qemu)
            try:
                qemu.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                _kill_group(qemu)
            host_s = time.monotonic() - t0
            q_rc, s_rc = qemu.returncode, srv.returncode
            if not silent:
                break
            (tmp / "mon.sock").unlink(missing_ok=True)
            sock.unlink(missing_ok=True)
    finally:
        for p in (srv, qemu):
            if p is not None:
                _kill_group(p)
        shutil.rmtree(tmp, ignore_errors=True)

    srv_lines = [ln for ln in (srv_err or "").splitlines() if ln.strip()]
    if stalled is not None:
        logged = _ticks_logged(out / "plant.csv")
        raise UserError(
            (
                f"the HIL run took longer than {timeout_s:g} s"
                if timeout_s is not None
                else f"the HIL run stood still for {stalled:.0f} s (neither the plant log nor the downlink grew)"
            )
            + f"; the plant server had logged {logged} of {total} ticks"
        )
    raw = (out / "downlink.bin").read_bytes() if (out / "downlink.bin").exists() else b""
    if q_rc != 0:
        text = raw.decode("latin-1")
        why = next((ln.strip() for ln in re.findall(r"(?:HARDFAULT|FATAL)[^\x00\n]*", text)), "")
        raise UserError(
            f"emulated firmware exited {q_rc} ({QEMU_EXIT.get(q_rc, 'unknown')})"
            + (f": {why}" if why else "")
            + (f"; plant server: {srv_lines[-1]}" if s_rc else "")
            + (f"; guest state in {out}/qemu-hang-*.txt" if hangs else "")
        )
    if s_rc != 0:
        raise UserError(
            f"plant server exited {s_rc} ({SERVER_EXIT.get(s_rc, 'unknown')}): "
            + (srv_lines[-1] if srv_lines else "no message")
        )

    dec = FrameDecoder(rx_direction="down")
    tlm, acks = [], []
    for r in dec.feed_bulk(raw):
        if r.channel.name == "AEROCTL_TELEMETRY":
            tlm.append(r.message)
        elif r.channel.name == "AEROCTL_ACK":
            acks.append(r.message)
    plant = np.genfromtxt(out / "plant.csv", delimiter=",", names=True)
    if plant.shape[0] != total:
        raise UserError(f"plant server log has {plant.shape[0]} ticks, expected {total}")

    n_xhat = gs.entries[0].n_states if gs is not None else 12
    cols = runner_columns(n_xhat, sc.numeric)
    from .link import wire_const

    cond_first = wire_const("status_t", "ERRBIT_COND_FIRST")
    status_mask = (1 << cond_first) - 1
    cond_mask = (1 << (wire_const("status_t", "ERRBIT_TX_DROPPED") - cond_first)) - 1
    rows = [m for m in tlm if m.tick - 1 >= pre]
    data = {n: [] for n, _ in cols}
    for m in rows:
        k = m.tick - 1
        p = plant[k]
        fl = int(p["plant_flags"])
        eb = m.error_bits & 0xFFFFFFFF
        vals = {
            "t_s": (k - pre) / tick_hz,
            "tick": m.tick,
            "U_mps": p["U_mps"],
            "enc_h_counts": m.enc_raw_counts[0],
            "enc_alpha_counts": m.enc_raw_counts[1],
            "y_h_m": m.y_plunge_m,
            "y_alpha_rad": m.y_pitch_rad,
            "flap_fb_rad": math.nan,
            "flap_exc_rad": math.nan,
            "flap_cmd_rad": m.flap_cmd_rad,
            "flap_applied_rad": m.flap_applied_rad,
            "pulse_us": m.servo_pulse_us,
            "servo_latched_rad": p["servo_latched_rad"],
            "safety_state": m.safety_state,
            "trip_reason": m.trip_reason,
            "entry": -1,
            "status_bits": eb & status_mask,
            "cond_mask": (eb >> cond_first) & cond_mask,
            "overruns_total": m.tick_overrun_count,
            "glitches_total": 0,
            "plant_flags": fl,
            "stall": 1 if fl & 1 else 0,
            "stop": 1 if fl & 6 else 0,
        }
        for i in range(n_xhat):
            vals[f"xhat_{i}"] = m.xhat[i] if i < m.n_states else 0.0
        if m is rows[0]:
            unknown = [n for n, _ in cols if n not in vals and n not in plant.dtype.names]
            if unknown:
                raise UserError(
                    f"run-file column {unknown[0]!r} (the host runner's) has no source "
                    "in the QEMU path (aeroctl.target)"
                )
        for n, _ in cols:  # the rest is the plant's true state (h_m .. zeta_beta2) from its log
            data[n].append(vals[n] if n in vals else p[n])
    columns = {n: np.asarray(data[n], dtype=t) for n, t in cols}
    trip_names = _names("TRIP_")
    last = tlm[-1] if tlm else None
    meta = {
        "runner": "qemu",
        "elf": str(elf),
        "model": sc.model,
        "gains": sc.gains or "",
        "gain_set_name": gs.name if gs else "",
        "open_loop": sc.open_loop,
        "tick_hz": tick_hz,
        "substeps": sc.substeps,
        "servo_hz": sc.servo_hz or 0.0,
        "duration_s": sc.duration_s,
        "preroll_s": PREROLL_S,
        "ic": [sc.ic_h_m, sc.ic_alpha_rad],
        "cam": sc.cam,
        "friction": sc.friction,
        "hard_stops": sc.hard_stops,
        "n_xhat": n_xhat,
        "fault_state_code": wire_const("status_t", "STATE_FAULT"),
        "trip_reasons": trip_names,
        "safety_modes": _names("STATE_"),
        "telemetry_decimation": HIL_DECIMATION,
        "not_on_wire": NOT_ON_WIRE,
    }
    write_run(out / "run.bin", columns, meta)
    run = read_run(out / "run.bin")
    if len(run) == 0:
        raise UserError("the emulated firmware sent no telemetry after the release")
    res = classify(run, trip_names=trip_names)
    ack_by_seq = {a.seq: a for a in acks}
    refused = [{"seq": a.seq, "op": a.request_op, "result": a.result} for a in acks if a.result != 0]
    res["scenario"] = sc.name
    res["runner_exit"] = 0
    res["runner_messages"] = srv_lines
    res["gains"] = None if gs is None else {"file": sc.gains, "name": gs.name, "hash": gs.file_sha256}
    res["run_file"] = str(out / "run.bin")
    res["target"] = {
        "qemu_exit": q_rc,
        "elf": str(elf),
        "ticks": total,
        "host_seconds": host_s,
        "host_ms_per_tick": 1e3 * host_s / total,
        "telemetry_frames": len(tlm),
        "acks": len(acks),
        "refused": refused,
        "test_end_acked": end_seq in ack_by_seq,
        "forged_seqs": forged_seqs,
        "forged_acked": [s for s in forged_seqs if s in ack_by_seq],
        "auth_failure_count": last.auth_failure_count if last else None,
        "frames_dropped_count": last.frames_dropped_count if last else None,
        "crc_error_count": last.crc_error_count if last else None,
        "downlink_errors": {k.name: v for k, v in dec.errors.items() if v},
        "hangs": hangs,
    }
    return run, res
