"""`aeroctl log`'s two receivers record the same thing: the C receiver (aeroctl.ops.logrx, no
Python call per message) and lcm-python's subscription, side by side on one udpm bus
(loopback multicast, ttl=0, a random port) fed the same hostile mix: telemetry with a firmware
restart, status messages (the tick rate), telemetry of the wrong size and fingerprint, other
AEROCTL_* channels, a 60 kB message, a fragmented one, foreign channels and datagrams that are
no LCM. Their rrd rows, event logs and summaries agree. Without the C library the logger falls
back to lcm-python with one line, and the C receiver counts every message it loses.
No timing: the loggers drain what was sent when they are stopped."""

from __future__ import annotations

import random
import socket
import struct
import time

import numpy as np
import pytest

from aeroctl.errors import UserError
from aeroctl.link import new_message
from aeroctl.ops import logger as lg
from aeroctl.ops import logrx
from aeroctl.rrd import read_rrd_scalars

GROUP = "239.255.76.67"

needs_c = pytest.mark.skipif(not logrx.LIB_PATH.exists(), reason="build/host/liblogrx.so not built (make logrx)")


def _url(port: int) -> str:
    return f"udpm://{GROUP}:{port}?ttl=0"


def _telemetry(tick: int, rng) -> bytes:
    m = new_message("telemetry_t")
    m.tick, m.time_us, m.n_states = tick, 1000 * tick, 12
    m.y_plunge_m, m.y_pitch_rad = float(np.float32(rng.normal(0, 0.01))), float(np.float32(rng.normal()))
    m.flap_cmd_rad, m.flap_applied_rad = float(np.float32(rng.normal())), float(np.float32(rng.normal()))
    m.xhat = [float(np.float32(v)) for v in rng.normal(size=16)]
    m.safety_state, m.trip_reason = int(rng.integers(0, 4)), int(rng.integers(0, 10))
    m.frames_dropped_count, m.auth_failure_count = tick // 100, tick // 300
    return m.encode()


def _status(hz: int) -> bytes:
    s = new_message("status_t")
    s.tick_rate_hz = hz
    return s.encode()


def _raw_sender():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    return s


def _fragmented(channel: str, data: bytes, seqno: int, parts: int) -> list[bytes]:
    """LCM's LC03 datagrams of one message: fragment 0 carries the channel."""
    cut = [len(data) * i // parts for i in range(parts + 1)]
    out = []
    for i in range(parts):
        hdr = struct.pack(">IIIIHH", 0x4C433033, seqno, len(data), cut[i], i, parts)
        body = (channel.encode() + b"\0" if i == 0 else b"") + data[cut[i] : cut[i + 1]]
        out.append(hdr + body)
    return out


def _publish_mix(url: str, port: int) -> int:
    """The same input for both receivers; returns the telemetry frames of the right type sent."""
    import lcm

    rng = np.random.default_rng(7)
    lc = lcm.LCM(url)
    raw = _raw_sender()
    good = 0
    lc.publish("AEROCTL_STATUS", _status(500))
    for k in range(1, 1501):
        lc.publish("AEROCTL_TELEMETRY", _telemetry(k, rng))
        good += 1
        if k % 100 == 0:
            time.sleep(0.002)  # a gentle pace: neither receiver's queue is what is tested here
    bad = bytearray(_telemetry(5, rng))
    lc.publish("AEROCTL_TELEMETRY", bytes(bad[:-1]))  # short
    lc.publish("AEROCTL_TELEMETRY", bytes(bad) + b"\0")  # long
    bad[0] ^= 1
    lc.publish("AEROCTL_TELEMETRY", bytes(bad))  # another fingerprint
    lc.publish("AEROCTL_GAIN_ENTRY", bytes(rng.integers(0, 256, 60000, dtype=np.uint8)))
    lc.publish("OTHER_TOOL", b"not ours")
    lc.publish("AEROCTL_STATUS", b"\0" * 8)  # a status that does not decode
    dest = (GROUP, port)
    for d in (b"junk", b"LC02\0\0\0\1" + b"x" * 80, b"XXXX" + b"\0" * 40):  # no LCM message
        raw.sendto(d, dest)
    for d in _fragmented("AEROCTL_BIG", bytes(rng.integers(0, 256, 150_000, dtype=np.uint8)), 77, 3):
        raw.sendto(d, dest)
    lc.publish("AEROCTL_STATUS", _status(250))
    for k in range(1, 801):  # a firmware restart: the tick counts again
        lc.publish("AEROCTL_TELEMETRY", _telemetry(k, rng))
        good += 1
    raw.close()
    return good


def _events(path):
    import lcm

    return [(e.eventnum, e.channel, bytes(e.data)) for e in lcm.EventLog(str(path), "r")]


@needs_c
def test_c_receiver_records_what_lcm_python_records(tmp_path, monkeypatch):
    monkeypatch.setattr(lg, "DRAIN_S", 600.0)  # the bound is what was sent, not time
    port = random.randint(20000, 60000)
    url = _url(port)
    loggers = {name: lg.TelemetryLogger(tmp_path / name, url, progress=False, receiver=name) for name in ("c", "lcm")}
    assert loggers["c"].rx is not None and loggers["c"].lc is None
    assert loggers["lcm"].rx is None and loggers["lcm"].lc is not None
    good = _publish_mix(url, port)
    summaries = {}
    for name, L in loggers.items():
        L.request_stop()
        summaries[name] = L.run()
    c, p = summaries["c"], summaries["lcm"]
    assert c["receiver"]["path"] == "c" and p["receiver"]["path"] == "lcm-python"
    assert c["receiver"]["malformed_datagrams"] == 3
    assert c["receiver"]["dropped_buffer_full"] == 0 and c["receiver"]["dropped_by_socket"] == 0
    for s in (c, p):
        s.pop("duration_s")
        s.pop("receiver")
    assert c == p
    assert c["telemetry"]["frames"] == good and c["telemetry"]["restarts"] == 1
    assert c["decode_errors"] == 4
    assert c["messages"]["AEROCTL_BIG"] == 1 and "OTHER_TOOL" not in c["messages"]
    rc, rp = (read_rrd_scalars(tmp_path / n / "telemetry.rrd") for n in ("c", "lcm"))
    assert set(rc) == set(rp) and "link/tick" in rc
    for ent in rp:
        np.testing.assert_array_equal(rc[ent][0], rp[ent][0], err_msg=ent)
        np.testing.assert_array_equal(rc[ent][1], rp[ent][1], err_msg=ent)
    assert len(rc["link/tick"][1]) == good
    ec, ep = (_events(tmp_path / n / "lcm.log") for n in ("c", "lcm"))
    assert [e[0] for e in ec] == list(range(len(ec)))
    assert ec == ep


@needs_c
def test_the_c_receiver_counts_what_its_full_buffer_drops(tmp_path):
    port = random.randint(20000, 60000)
    tl = new_message("telemetry_t").encode()
    # one buffer holds 4096 B: 22 telemetry events; nobody takes while 100 arrive
    rx, why = logrx.open_receiver(_url(port), "AEROCTL_", "AEROCTL_TELEMETRY", len(tl), 4096, 0)
    assert rx is not None, why
    try:
        import lcm

        lc = lcm.LCM(_url(port))
        for _ in range(100):
            lc.publish("AEROCTL_TELEMETRY", tl)
        rx.stop()
        got = 0
        while True:
            t = rx.take(1000)
            got += t.n_events
            if t.done and t.n_events == 0:
                break
        tot = t.totals
        assert 0 < got < 100
        assert tot["events"] == got and tot["datagrams"] == 100
        assert got + tot["dropped_full"] + tot["dropped_socket"] == 100
    finally:
        rx.close()


@needs_c
def test_the_c_receiver_counts_what_the_socket_drops(tmp_path):
    """A receive thread asleep (idle 3 s after its first read) behind a 4 KB socket buffer: the
    kernel drops most of a burst, and every datagram is either received or counted dropped."""
    port = random.randint(20000, 60000)
    tl = new_message("telemetry_t").encode()
    url = f"{_url(port)}&recv_buf_size=4096"
    rx, why = logrx.open_receiver(url, "AEROCTL_", "AEROCTL_TELEMETRY", len(tl), 1 << 20, 3_000_000)
    assert rx is not None, why
    try:
        import lcm

        lc = lcm.LCM(_url(port))
        lc.publish("AEROCTL_TELEMETRY", tl)
        first = rx.take(30_000)  # its first read: the thread sleeps now
        assert first.n_events == 1
        for _ in range(300):
            lc.publish("AEROCTL_TELEMETRY", tl)
        rx.stop()
        got = first.n_events
        while True:
            t = rx.take(1000)
            got += t.n_events
            if t.done and t.n_events == 0:
                break
        tot = t.totals
        assert tot["dropped_socket"] > 0
        assert got + tot["dropped_socket"] + tot["dropped_full"] == 301
    finally:
        rx.close()


def test_without_the_c_library_the_logger_falls_back_with_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(logrx, "LIB_PATH", tmp_path / "missing" / "liblogrx.so")
    monkeypatch.setattr(logrx, "_LIB", None)
    url = _url(random.randint(20000, 60000))
    L = lg.TelemetryLogger(tmp_path / "run", url, progress=False)
    err = capsys.readouterr().err
    assert L.rx is None and L.lc is not None
    assert err.count("\n") == 1 and "lcm-python" in err and "liblogrx.so is not built" in err
    import lcm

    lc = lcm.LCM(url)
    for k in range(1, 201):
        t = new_message("telemetry_t")
        t.tick = k
        lc.publish("AEROCTL_TELEMETRY", t.encode())
    L.request_stop()
    s = L.run()
    assert s["receiver"] == {"path": "lcm-python", "notice": err.strip()}
    assert s["telemetry"]["frames"] == 200 and s["telemetry"]["gaps"] == 0
    with pytest.raises(UserError, match="--receiver c: .*liblogrx.so is not built"):
        lg.TelemetryLogger(tmp_path / "run2", url, progress=False, receiver="c")


def test_a_transport_other_than_udpm_goes_through_lcm_python(tmp_path, capsys):
    L = lg.TelemetryLogger(tmp_path / "run", "memq://", progress=False)
    assert L.rx is None and capsys.readouterr().err == ""  # no notice: the C receiver is for udpm
    L.request_stop()
    assert "memq:// is not udpm://" in L.run()["receiver"]["notice"]
    with pytest.raises(UserError, match="--receiver c: memq:// is not udpm://"):
        lg.TelemetryLogger(tmp_path / "run2", "memq://", progress=False, receiver="c")


def test_udpm_urls_are_read_as_lcm_reads_them():
    assert logrx.parse_udpm("udpm://239.255.76.67:7692?ttl=0&recv_buf_size=8388608") == (GROUP, 7692, 8388608)
    assert logrx.parse_udpm("udpm://") == (GROUP, 7667, 0)
    assert logrx.parse_udpm("udpm://239.1.2.3") == ("239.1.2.3", 7667, 0)
    assert logrx.parse_udpm("memq://") is None
    with pytest.raises(ValueError, match="port"):
        logrx.parse_udpm("udpm://239.1.2.3:x")


@needs_c
def test_c_receiver_batches_are_bounded_and_rerun_holds_one_at_a_time(tmp_path, monkeypatch):
    """A take of 2.5 batches (all of it arrived before the loop ran) is logged in batches of at
    most FLUSH_ROWS, each after rerun wrote the one before; every message is logged or counted
    lost."""
    n = 2 * lg.FLUSH_ROWS + lg.FLUSH_ROWS // 2
    monkeypatch.setattr(lg, "DRAIN_S", 600.0)
    port = random.randint(20000, 60000)
    L = lg.TelemetryLogger(tmp_path / "run", _url(port), progress=False, receiver="c")
    calls = []
    write, wait = L.rrd.write_columns, L.rrd.wait_written
    monkeypatch.setattr(L.rrd, "write_columns", lambda cols, **kw: (calls.append(len(cols["tick"])), write(cols, **kw)))
    monkeypatch.setattr(L.rrd, "wait_written", lambda: (calls.append("wait"), wait()))
    import lcm

    lc = lcm.LCM(_url(port))
    msg = bytearray(new_message("telemetry_t").encode())
    for k in range(1, n + 1):
        msg[8:16] = k.to_bytes(8, "big")
        lc.publish("AEROCTL_TELEMETRY", bytes(msg))
        if k % 1000 == 0:
            time.sleep(0.001)  # room for the receive thread on a busy machine
    L.request_stop()
    s = L.run()
    lost = s["receiver"]["dropped_by_socket"] + s["receiver"]["dropped_buffer_full"]
    batches = [c for c in calls if c != "wait"]
    assert s["receiver"]["largest_take"] > lg.FLUSH_ROWS or lost  # the case under test
    assert sum(batches) == n - lost and len(batches) >= 3
    assert max(batches) <= lg.FLUSH_ROWS
    for i, c in enumerate(calls):
        if c != "wait":
            assert i > 0 and calls[i - 1] == "wait"
    assert s["telemetry"]["frames"] == n - lost
    assert len(_events(tmp_path / "run" / "lcm.log")) == n - lost


@needs_c
def test_the_c_receiver_survives_a_hostile_bus():
    """3,000 random datagrams (junk, short messages with bad or long channels, fragments of
    every bad size, offset and count): every one is read and counted, and a good message sent
    after them is still received whole."""
    port = random.randint(20000, 60000)
    url = f"{_url(port)}&recv_buf_size=8388608"
    rx, why = logrx.open_receiver(url, "AEROCTL_", "AEROCTL_TELEMETRY", 139, 1 << 20, 0)
    assert rx is not None, why
    rng = random.Random(3)
    raw = _raw_sender()
    dest = (GROUP, port)
    try:
        for i in range(3000):
            kind = rng.randrange(4)
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
            if kind == 0:
                d = junk[:40]
            elif kind == 1:
                ch = rng.choice([b"AEROCTL_TELEMETRY", b"AEROCTL_X", b"A" * 70, b"AEROCTL_\n", b""])
                d = struct.pack(">II", 0x4C433032, i) + ch + (b"\0" if rng.random() < 0.9 else b"") + junk
            else:
                size = rng.choice([0, 10, 1000, 5000, 2_000_000])
                off = rng.choice([0, 5, size, size + 10, 2**32 - 1]) % 2**32
                fno = rng.randrange(0, 3)
                head = (
                    rng.choice([b"AEROCTL_BIG", b"X" * 80]) + (b"\0" if rng.random() < 0.8 else b"")
                    if fno == 0
                    else b""
                )
                d = (
                    struct.pack(">IIIIHH", 0x4C433033, rng.randrange(4), size, off, fno, rng.randrange(0, 4))
                    + head
                    + junk
                )
            raw.sendto(d, dest)
            if i % 500 == 0:
                rx.take(0)
        good = new_message("telemetry_t")
        good.tick = 42
        import lcm

        lcm.LCM(_url(port)).publish("AEROCTL_TELEMETRY", good.encode())
        rx.stop()
        tlm = b""
        while True:
            t = rx.take(1000)
            tlm += bytes(t.tlm)
            if t.done and t.n_events == 0:
                break
        assert t.totals["datagrams"] == 3001 and t.totals["dropped_socket"] == 0 and t.totals["dropped_full"] == 0
        assert t.totals["malformed"] > 0 and t.totals["too_big"] > 0 and t.totals["ignored"] > 0
        assert good.encode() in tlm
    finally:
        raw.close()
        rx.close()


def _threads() -> int:
    """The C receiver's threads in this process (logrx.c names them)."""
    import os

    n = 0
    for t in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{t}/comm") as f:
                n += f.read().strip() == "aeroctl-logrx"
        except OSError:  # a thread that ended while we looked
            pass
    return n


@needs_c
def test_a_logger_that_does_not_run_lets_go_of_its_receive_thread(tmp_path):
    """close() (or a with block) ends the C receiver's thread of a logger that never ran, and a
    logger whose set-up fails after the receiver opened ends it itself; a closed one refuses
    to run."""
    before = _threads()
    with lg.TelemetryLogger(tmp_path / "run", _url(random.randint(20000, 60000)), progress=False, receiver="c") as L:
        assert L.rx is not None and _threads() == before + 1
    assert _threads() == before
    with pytest.raises(RuntimeError, match="closed"):
        L.run()
    L.close()  # twice: nothing
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "lcm.log").mkdir()  # the event log cannot be opened: a StorageError
    with pytest.raises(lg.StorageError, match="lcm.log: cannot create"):
        lg.TelemetryLogger(
            tmp_path / "bad", _url(random.randint(20000, 60000)), progress=False, force=True, receiver="c"
        )
    assert _threads() == before
