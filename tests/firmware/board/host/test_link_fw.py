"""aeroctl-fw end to end on a pty: a signed ARM built with aeroctl.link gets its ack back,
telemetry and status decode with the Python link package, a forged command is refused and
counted, OP_TEST_END ends the process with its code; rig text rendering is deterministic."""

import os
import select
import subprocess
import time
import tty

import pytest
from aeroctl.errors import UserError
from aeroctl.link import (
    FrameDecoder,
    Signer,
    encode_frame,
    generate_key_file,
    load_channels,
    make_command,
    new_message,
)
from aeroctl.link.lcmgen import import_msgs
from aeroctl.paths import BUILD_DIR
from aeroctl.paths import REPO_ROOT as ROOT
from aeroctl.rigcodegen import render_header, render_text, write_rig_files

pytestmark = pytest.mark.realtime


MODEL = ROOT / "gains" / "models" / "nata-1997.toml"
FW = {"float": BUILD_DIR / "host" / "aeroctl-fw", "fixed": BUILD_DIR / "host" / "aeroctl-fw-fixed"}


class Fw:
    def __init__(self, exe, tmp_path):
        self.key = generate_key_file(tmp_path / "rig.key")
        write_rig_files(MODEL, tmp_path)
        self.proc = subprocess.Popen(
            [
                str(exe),
                "--model",
                str(MODEL),
                "--rig",
                str(tmp_path / "rig_config.txt"),
                "--key-file",
                str(tmp_path / "rig.key"),
                "--realtime",
                "--duration",
                "60",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        assert line.startswith("link: "), (line, self.proc.stderr.read() if self.proc.poll() is not None else "")
        self.fd = os.open(line.split(": ", 1)[1].strip(), os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)
        self.dec = FrameDecoder(rx_direction="down")
        self.signer = Signer(self.key)
        self.table = load_channels()
        # as the bridge after a boot: a heartbeat echoing the status's boot id gives the
        # firmware its time (before it, it takes no other signed frame)
        st, _ = self.read_until(lambda m: m.channel.name == "AEROCTL_STATUS")
        hb = new_message("gs_heartbeat_t")
        hb.boot_id = st.message.boot_id
        self.send("AEROCTL_GS_HEARTBEAT", hb, Signer(self.key, sender=1))

    def send(self, channel, msg, signer=None):
        os.write(self.fd, encode_frame(self.table.get(channel), msg, signer or self.signer))

    def read_until(self, pred, timeout=20.0):
        got = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            r, _, _ = select.select([self.fd], [], [], 0.2)
            if r:
                for m in self.dec.feed(os.read(self.fd, 4096)):
                    got.append(m)
                    if pred(m):
                        return m, got
        raise AssertionError(f"timed out; got {[m.channel.name for m in got][-10:]}")

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=20)
        os.close(self.fd)


@pytest.fixture(params=["float", "fixed"])
def fw(request, tmp_path):
    exe = FW[request.param]
    if not exe.exists():
        pytest.fail(f"{exe} missing: run `make test` (it builds it)")
    f = Fw(exe, tmp_path)
    yield f
    f.close()


def _is_ack(seq):
    return lambda m: m.channel.name == "AEROCTL_ACK" and m.message.seq == seq


def test_signed_arm_is_acked_and_telemetry_status_decode(fw):
    M = import_msgs()
    C, A = M.command_t, M.ack_t
    # no gain set loaded: the active hash is all zeros, so arming is refused for NO_GAINS
    fw.send("AEROCTL_COMMAND", make_command(C.OP_ARM, seq=11, expect_gain_set_hash=bytes(32)))
    ack, got = fw.read_until(_is_ack(11))
    assert ack.message.request_op == C.OP_ARM and ack.message.request_channel == 16
    assert ack.message.result == A.NACK_NO_GAINS
    assert ack.message.safety_state == M.status_t.STATE_DISARMED
    # the expected-hash check of the link
    fw.send("AEROCTL_COMMAND", make_command(C.OP_ARM, seq=12, expect_gain_set_hash=b"\x01" * 32))
    ack, _ = fw.read_until(_is_ack(12))
    assert ack.message.result == A.NACK_HASH_MISMATCH
    fw.send("AEROCTL_COMMAND", make_command(C.OP_SET_DECIMATION, seq=13, telemetry_decimation=50))
    ack, _ = fw.read_until(_is_ack(13))
    assert ack.message.result == A.RESULT_OK
    tlm, _ = fw.read_until(lambda m: m.channel.name == "AEROCTL_TELEMETRY")
    assert tlm.message.safety_state == 0 and 0 <= tlm.message.enc_raw_counts[0] <= 65535
    st, _ = fw.read_until(lambda m: m.channel.name == "AEROCTL_STATUS")
    assert st.message.protocol_version == fw.table.protocol_version
    assert st.message.tick_rate_hz == 1000.0


def test_forged_command_is_refused_and_counted_then_test_end_exits(fw):
    M = import_msgs()
    C = M.command_t
    forger = Signer(bytes(32))
    fw.send("AEROCTL_COMMAND", make_command(C.OP_DISARM, seq=21), signer=forger)
    fw.send("AEROCTL_COMMAND", make_command(C.OP_SET_DECIMATION, seq=22, telemetry_decimation=20))
    ack, got = fw.read_until(_is_ack(22))
    assert not any(m.channel.name == "AEROCTL_ACK" and m.message.seq == 21 for m in got)
    tlm, _ = fw.read_until(lambda m: m.channel.name == "AEROCTL_TELEMETRY")
    assert tlm.message.auth_failure_count == 1 and tlm.message.frames_dropped_count == 1
    fw.send("AEROCTL_COMMAND", make_command(C.OP_TEST_END, seq=23, entry_index=5))
    ack, _ = fw.read_until(_is_ack(23))
    assert fw.proc.wait(timeout=20) == 5


@pytest.mark.parametrize("variant", ["float"])
def test_sigterm_gives_exit_status_zero(variant, tmp_path):
    f = Fw(FW[variant], tmp_path)
    f.proc.terminate()
    assert f.proc.wait(timeout=20) == 0
    f.close()


def test_bad_rig_file_is_a_one_line_error(tmp_path):
    write_rig_files(MODEL, tmp_path)
    generate_key_file(tmp_path / "k")
    bad = tmp_path / "bad.txt"
    bad.write_text((tmp_path / "rig_config.txt").read_text().replace("servo_travel_deg = 32", "servo_travel_deg = -1"))
    r = subprocess.run(
        [
            str(FW["float"]),
            "--model",
            str(MODEL),
            "--rig",
            str(bad),
            "--key-file",
            str(tmp_path / "k"),
            "--stdio",
            "--duration",
            "0.01",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "servo_travel_deg" in r.stderr


def test_rig_render_is_deterministic_and_complete(tmp_path):
    h = render_header(MODEL)
    assert h == render_header(MODEL) and "static const app_rig_t app_rig_config" in h
    assert ".servo_pulse_neutral_us = 1500.0f," in h and ".plunge_m_per_count = 9.99999975e-06f," not in h
    t = render_text(MODEL)
    assert "pitch_counts_per_rev = 10000" in t and "model_name = nata-1997" in t
    broken = tmp_path / "m.toml"
    broken.write_text(MODEL.read_text().replace("pulse_us_per_deg = 10.0", ""))
    with pytest.raises(UserError, match="pulse_us_per_deg"):
        render_text(broken)
