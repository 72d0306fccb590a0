"""Plant server lockstep: a scripted fake firmware on a UNIX socket checks sensor frames, replies, mismatches and silence."""

import os
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

from aeroctl.link.channels import load_channels
from aeroctl.link.framing import FrameDecoder, encode_frame
from aeroctl.link.messages import new_message

ROOT = Path(__file__).resolve().parents[2]
SERVER = ROOT / "build" / "host" / "plant_server"
MODEL = ROOT / "gains" / "models" / "nata-1997.toml"
TABLE = load_channels()


def actuator_frame(tick, pulse_us):
    m = new_message("hil_actuator_t")
    m.tick, m.servo_pulse_us = tick, pulse_us
    return encode_frame(TABLE.get("hil_actuator_t"), m)


def telemetry_frame():
    return encode_frame(TABLE.get("telemetry_t"), new_message("telemetry_t"))


def start_server(path, *args):
    """A listening UNIX socket at ``path`` (the fake firmware's side, as QEMU's) and the server
    started against it with ``args``: (socket, process)."""
    lsock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lsock.bind(path)
    lsock.listen(1)
    argv = ["timeout", "60", str(SERVER), "--model", str(MODEL), "--connect", path, *map(str, args)]
    return lsock, subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)


def run_fake_firmware(reply, ticks, extra_args=(), timeout_ms=3000):
    """Start the server against a fake firmware; reply(k, counts) returns the bytes to send
    back for the sensor frame of tick k, or None to go silent. Returns (rc, stderr, sensors, log)."""
    assert SERVER.is_file(), f"{SERVER} missing: make test builds it"
    with tempfile.TemporaryDirectory(prefix="ps") as tmp:
        path, log = os.path.join(tmp, "fw.sock"), os.path.join(tmp, "log.csv")
        lsock, proc = start_server(path, "--ticks", ticks, "--reply-timeout-ms", timeout_ms, "--log", log, *extra_args)
        lsock.settimeout(60)  # a server that died before connecting must not hang the run
        conn, _ = lsock.accept()
        conn.settimeout(10)
        conn.sendall(actuator_frame(-1, 1500.0))  # ready
        dec = FrameDecoder(rx_direction="up", table=TABLE)
        sensors, silent = [], False
        while not silent and len(sensors) < ticks:
            data = conn.recv(4096)
            if not data:
                break
            for r in dec.feed(data):
                assert r.channel.type_name == "hil_sensor_t"
                k, counts = r.message.tick, list(r.message.enc_raw_counts)
                sensors.append((k, counts))
                out = reply(k, counts)
                if out is None:
                    silent = True
                    break
                conn.sendall(out)
        _, err = proc.communicate(timeout=30)
        conn.close()
        lsock.close()
        rows = Path(log).read_text().splitlines()[1:] if os.path.exists(log) else []
        return proc.returncode, err.strip(), sensors, rows


def test_lockstep_runs_every_tick_and_drives_the_plant():
    # A pulse 10 us above neutral is +1 deg of flap: the plant must move off zero.
    rc, err, sensors, rows = run_fake_firmware(lambda k, c: actuator_frame(k, 1510.0), 200, ["--airspeed", "10"])
    assert rc == 0, err
    assert [k for k, _ in sensors] == list(range(200))
    assert sensors[0][1] == [0, 0]  # at rest, zeroed encoders
    assert len(rows) == 200 and rows[-1].split(",")[0] == "199"
    beta = [float(r.split(",")[4]) for r in rows]
    assert beta[-1] == pytest.approx(0.01745, rel=0.05)
    assert "200 ticks in lockstep" in err


def test_initial_plunge_shows_in_the_first_counts():
    rc, err, sensors, _ = run_fake_firmware(lambda k, c: actuator_frame(k, 1500.0), 3, ["--plunge0", "0.01"])
    assert rc == 0, err
    assert sensors[0][1][0] != 0


def test_other_downlink_frames_are_skipped():
    rc, err, sensors, _ = run_fake_firmware(lambda k, c: telemetry_frame() + actuator_frame(k, 1500.0), 20)
    assert rc == 0, err
    assert "20 other frames" in err


def test_tick_mismatch_is_detected():
    rc, err, sensors, _ = run_fake_firmware(lambda k, c: actuator_frame(k + 1 if k == 5 else k, 1500.0), 20)
    assert rc == 4, err
    assert "tick mismatch: sent tick 5, reply is for tick 6" in err


def test_missing_reply_is_detected():
    rc, err, sensors, _ = run_fake_firmware(
        lambda k, c: None if k == 7 else actuator_frame(k, 1500.0), 20, timeout_ms=200
    )
    assert rc == 3, err
    assert "missing or late reply to tick 7" in err


def test_server_waits_for_the_ready_frame():
    # Replies arrive, but the opening ready frame is missing: the first reply (tick 0) comes
    # where tick -1 was expected, so the server refuses before it steps the plant.
    assert SERVER.is_file()
    with tempfile.TemporaryDirectory(prefix="ps") as tmp:
        path = os.path.join(tmp, "fw.sock")
        lsock, proc = start_server(path, "--ticks", 5, "--connect-timeout-ms", 300)
        lsock.settimeout(60)  # a server that died before connecting must not hang the run
        conn, _ = lsock.accept()
        conn.sendall(actuator_frame(0, 1500.0))
        _, err = proc.communicate(timeout=30)
        conn.close()
        lsock.close()
    assert proc.returncode == 4, err
    assert "expected the ready frame" in err


def slow_firmware(tmp, read_bytes, timeout_ms, burst=4096, ticks=3):
    """A fake firmware that takes the bytes of tick 0 (a burst of ``burst`` operator bytes, then
    the sensor frame) ``read_bytes(conn)`` at a time, as QEMU's USART delivers a gain upload,
    then answers every tick. Returns (rc, stderr)."""
    import struct

    path, inject = os.path.join(tmp, "fw.sock"), os.path.join(tmp, "inject.bin")
    # operator bytes the firmware skips: empty frames (lone delimiters) are no frame at all
    Path(inject).write_bytes(struct.pack("<II", 0, burst) + bytes(burst))
    lsock, proc = start_server(path, "--ticks", ticks, "--reply-timeout-ms", timeout_ms, "--inject", inject)
    lsock.settimeout(60)  # a server that died before connecting must not hang the run
    conn, _ = lsock.accept()
    conn.settimeout(30)
    conn.sendall(actuator_frame(-1, 1500.0))
    dec = FrameDecoder(rx_direction="up", table=TABLE)
    k = 0
    while k < ticks:
        data = read_bytes(conn) if k == 0 else conn.recv(4096)
        if data is None:  # stuck: take nothing more, wait for the server to give up
            break
        if not data:
            break
        for r in dec.feed(data):
            if r.channel.type_name == "hil_sensor_t":
                assert r.message.tick == k
                try:
                    conn.sendall(actuator_frame(k, 1500.0))
                except OSError:  # the server gave up: its exit says why
                    k = ticks
                    break
                k += 1
    _, err = proc.communicate(timeout=60)
    conn.close()
    lsock.close()
    return proc.returncode, err.strip()


def test_a_slowly_delivered_tick_is_waited_for_while_the_firmware_takes_its_bytes(tmp_path):
    # 4 KB taken 16 bytes every 10 ms: 2.6 s or more to deliver, far past the 1 s reply clock,
    # but the firmware keeps taking bytes (as QEMU's USART on a loaded host), so it is not dead
    import time

    def trickle(conn):
        time.sleep(0.01)
        return conn.recv(16)

    rc, err = slow_firmware(str(tmp_path), trickle, timeout_ms=1000)
    assert rc == 0, err
    assert "3 ticks in lockstep" in err


def test_a_firmware_that_stops_taking_bytes_is_declared_missing(tmp_path):
    taken = []

    def stuck(conn):
        if taken:
            return None
        taken.append(1)
        return conn.recv(16)

    rc, err = slow_firmware(str(tmp_path), stuck, timeout_ms=300)
    assert rc == 3, err
    assert "missing or late reply to tick 0 (the firmware took none of its last bytes for 300 ms" in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--ticks", "0"], "bad value for --ticks"),
        (["--frobnicate"], "unknown option --frobnicate"),
        (["--airspeed", "fast"], "bad value for --airspeed"),
    ],
)
def test_bad_arguments_give_one_line(args, msg):
    p = subprocess.run(
        [str(SERVER), "--model", str(MODEL), "--connect", "/nonexistent/x", *args],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert p.returncode == 1
    assert msg in p.stderr and len(p.stderr.strip().splitlines()) == 1
