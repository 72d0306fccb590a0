"""Storage that fails loud: `aeroctl log` on a small file system that fills
up (a tmpfs in a private mount namespace), and with a file-size limit that makes a write fail
(RLIMIT_FSIZE, SIGXFSZ ignored: the seam for EIO-like errors), stops with one line and exit code
6 instead of reporting progress over a lost run; the LCM log and the rrd it leaves are readable
and hold an intact run of what arrived; with too little free space it does not start."""

from __future__ import annotations

import json
import resource
import shutil
import signal
import subprocess
import textwrap

import pytest

from ops_harness import PY, REPO, Net, Proc

pytestmark = [pytest.mark.realtime, pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare")]

PUBLISHER = textwrap.dedent("""
    import lcm, os, sys, time
    from aeroctl.link import new_message
    lc = lcm.LCM(os.environ["LCM_DEFAULT_URL"])
    junk = os.urandom(60000)
    tick = 0
    while True:
        for _ in range(10):
            tick += 10
            m = new_message("telemetry_t")
            m.tick = tick
            m.time_us = tick * 1000
            lc.publish("AEROCTL_TELEMETRY", m.encode())
        lc.publish("AEROCTL_GAIN_ENTRY", junk)   # a flood of big messages fills the disk fast
        time.sleep(0.01)
""")

CHECK = textwrap.dedent("""
    import json, sys
    import lcm
    from aeroctl.ops.runlog import load_recorded_run
    run = sys.argv[1]
    n = 0
    for ev in lcm.EventLog(run + "/lcm.log", "r"):
        n += 1
    out = {"events": n}
    for src in ("lcm", "rrd"):
        rec = load_recorded_run(run, src)
        t = rec["tick"]
        out[src] = {"frames": len(rec), "increasing": bool((t[1:] > t[:-1]).all()), "ticks": t.tolist()}
    print(json.dumps(out))
""")


@pytest.fixture
def net():
    n = Net()
    yield n
    n.close()


def _start_publisher(net, tmp_path):
    pub = Proc(net, [PY, "-c", PUBLISHER], tmp_path / "pub.log")
    return pub


def _in_tmpfs(net, tmp_path, size_mb: int, log_args: str, timeout_s: float = 180.0):
    """Run the logger on a tmpfs of size_mb in a private mount namespace, then the checker there."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = (
        f"mount -t tmpfs -o size={size_mb}m tmpfs {mnt} || exit 99; "
        f"{PY} -m aeroctl.ops.cli log --out {mnt}/run --quiet {log_args} 2>{tmp_path}/log.err; "
        f"echo rc=$?; {PY} -c '{CHECK}' {mnt}/run"
    )
    return subprocess.run(
        ["unshare", "-m", "--", "sh", "-c", script],
        capture_output=True,
        text=True,
        env=net.env(),
        preexec_fn=net.preexec(),
        cwd=REPO,
        timeout=timeout_s,
    )


def test_a_disk_running_full_stops_the_logger_with_one_line_and_readable_files(net, tmp_path):
    pub = _start_publisher(net, tmp_path)
    try:
        r = _in_tmpfs(net, tmp_path, 12, "--reserve-mb 3 --duration 120")
    finally:
        pub.stop()
    if "rc=" not in r.stdout:
        pytest.skip(f"no tmpfs in a mount namespace here: {r.stderr[-300:]}")
    err = (tmp_path / "log.err").read_text()
    assert "rc=6" in r.stdout, (r.stdout, err)
    assert err.count("\n") == 1 and "Traceback" not in err and "MiB free" in err, err
    res = json.loads(r.stdout.strip().splitlines()[-1])
    _judge(res, 50)


def _judge(res, min_frames):
    """Both files readable to the end, ticks strictly increasing (no torn or repeated event),
    and the rrd holds what the LCM log holds (the bus may lose a datagram under load: that is a
    gap in both, not a storage fault)."""
    assert res["events"] > min_frames
    for src in ("lcm", "rrd"):
        assert res[src]["frames"] > 0 and res[src]["increasing"], (src, res[src]["frames"])
    assert res["lcm"]["frames"] > min_frames
    assert set(res["rrd"]["ticks"]) <= set(res["lcm"]["ticks"])


def test_too_little_free_space_refuses_to_start(net, tmp_path):
    r = _in_tmpfs(net, tmp_path, 8, "--reserve-mb 16 --duration 5")
    if "rc=" not in r.stdout:
        pytest.skip(f"no tmpfs in a mount namespace here: {r.stderr[-300:]}")
    err = (tmp_path / "log.err").read_text()
    assert "rc=6" in r.stdout and err.count("\n") == 1 and "need at least" in err, (r.stdout, err)


@pytest.mark.parametrize("receiver", ["c", "lcm"])
def test_a_failing_write_stops_the_logger_and_keeps_whole_events(net, tmp_path, receiver):
    """Both receivers; the C one's first take holds several 60 kB events (a write of one chunk
    crossing the limit), which are cut back to the last whole event that reached the file."""

    def limit():
        net.preexec()()
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, 1 << 20))

    pub = _start_publisher(net, tmp_path)
    try:
        r = subprocess.run(
            [
                PY,
                "-m",
                "aeroctl.ops.cli",
                "log",
                "--out",
                str(tmp_path / "run"),
                "--quiet",
                "--reserve-mb",
                "1",
                "--duration",
                "120",
                "--receiver",
                receiver,
            ],
            capture_output=True,
            text=True,
            env=net.env(),
            preexec_fn=limit,
            cwd=REPO,
            timeout=180,
        )
    finally:
        pub.stop()
    assert r.returncode == 6, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and "write failed" in r.stderr and "Traceback" not in r.stderr, r.stderr
    c = subprocess.run([PY, "-c", CHECK, str(tmp_path / "run")], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert c.returncode == 0, c.stderr
    _judge(json.loads(c.stdout), 20)
