"""Test harness for the ground-station ops tests: a private network namespace for LCM (else a
local-only multicast URL on a random port), processes started inside it, a firmware (the real
host build or the scripted fake) with its ``link: /dev/pts/N`` line, the bridge, and verbs.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
PY = str(REPO / ".venv" / "bin" / "python")
FW_BIN = REPO / "build" / "host" / "aeroctl-fw"
FAKE_FW = Path(__file__).with_name("fake_fw.py")
CLONE_NEWNET = 0x40000000


class Net:
    """Where the test's LCM traffic lives. ``preexec`` joins the private namespace if any."""

    def __init__(self):
        self.port = random.randint(20000, 60000)
        self.url = f"udpm://239.255.76.67:{self.port}?ttl=0"
        self.holder = None
        self.private = False
        if os.geteuid() == 0 and shutil.which("unshare") and shutil.which("ip"):
            h = subprocess.Popen(
                [
                    "unshare",
                    "-n",
                    "--",
                    "sh",
                    "-c",
                    "ip link set lo up && ip route add 224.0.0.0/4 dev lo && echo ready && exec sleep 100000",
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            if h.stdout.readline().strip() == "ready":
                self.holder, self.private = h, True
            else:
                h.kill()
                h.wait()

    def preexec(self):
        if self.holder is None:
            return None
        path = f"/proc/{self.holder.pid}/ns/net"

        def join():
            fd = os.open(path, os.O_RDONLY)
            if ctypes.CDLL(None, use_errno=True).setns(fd, CLONE_NEWNET) != 0:
                os._exit(97)
            os.close(fd)

        return join

    def env(self, key_file=None) -> dict:
        e = dict(os.environ, LCM_DEFAULT_URL=self.url, PYTHONUNBUFFERED="1", AEROCTL_TIMEOUT_S="3")
        e.pop("AEROCTL_KEY_FILE", None)
        if key_file:
            e["AEROCTL_KEY_FILE"] = str(key_file)
        return e

    def udp_rcvbuf_errors(self) -> int | None:
        """UDP datagrams the kernel dropped in this network because a socket's receive buffer
        was full (a reader that did not run in time); None without a private namespace, where
        the host's counter mixes in every other program."""
        if self.holder is None:
            return None
        lines = [
            ln.split()
            for ln in Path(f"/proc/{self.holder.pid}/net/snmp").read_text().splitlines()
            if ln.startswith("Udp:")
        ]
        return int(lines[1][lines[0].index("RcvbufErrors")])

    def close(self):
        if self.holder is not None:
            self.holder.kill()
            self.holder.wait()


class Proc:
    """A background process with its output going to a file."""

    def __init__(self, net: Net, argv, log: Path, key_file=None):
        self.log = log
        self.f = open(log, "w")
        self.p = subprocess.Popen(
            [str(a) for a in argv],
            stdout=self.f,
            stderr=subprocess.STDOUT,
            env=net.env(key_file),
            preexec_fn=net.preexec(),
            cwd=REPO,
            start_new_session=True,
        )

    def text(self) -> str:
        return self.log.read_text()

    def wait_for(self, pattern: str, timeout_s: float = 60.0) -> re.Match:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = re.search(pattern, self.text())
            if m:
                return m
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.log.name}: no {pattern!r} within {timeout_s} s; output:\n{self.text()[-3000:]}")

    def stop(self, sig=signal.SIGTERM, timeout_s: float = 10.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.f.close()
        return self.p.returncode


def aeroctl(net: Net, *args, key_file=None, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
    """Run one verb in the test's network; returns the completed process (never raises)."""
    return subprocess.run(
        [PY, "-m", "aeroctl.ops.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=net.env(key_file),
        preexec_fn=net.preexec(),
        cwd=REPO,
        timeout=timeout_s,
    )


_OPERATOR = r"""
import contextlib, io, json, sys
from aeroctl.ops import cli
print("ready", flush=True)
for line in sys.stdin:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(json.loads(line))
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    sys.__stdout__.write(json.dumps({"rc": rc, "out": out.getvalue(), "err": err.getvalue()}) + "\n")
    sys.__stdout__.flush()
"""


class Operator:
    """One Python process in the test's network that runs ops verbs in process
    (``aeroctl.ops.cli.main(argv)``, the code of ``aeroctl VERB``) one after another: the imports
    are paid once, so a verb takes milliseconds where starting a Python takes seconds on a
    loaded machine (what an operator's sequence with a deadline, such as arming right after a
    release, needs)."""

    def __init__(self, net: Net, key_file=None, timeout_s: float = 180.0):
        self.p = subprocess.Popen(
            [PY, "-c", _OPERATOR],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=net.env(key_file),
            preexec_fn=net.preexec(),
            cwd=REPO,
        )
        if self._line(timeout_s) != "ready":
            self.close()
            raise AssertionError("the operator process did not start")

    def _line(self, timeout_s: float) -> str:
        import select

        ready, _, _ = select.select([self.p.stdout], [], [], timeout_s)
        return self.p.stdout.readline().strip() if ready else ""

    def run(self, *args, timeout_s: float = 180.0) -> subprocess.CompletedProcess:
        """One verb; a completed process as :func:`aeroctl` returns (never raises but on a hang)."""
        import json

        argv = [str(a) for a in args]
        self.p.stdin.write(json.dumps(argv) + "\n")
        self.p.stdin.flush()
        line = self._line(timeout_s)
        if not line:
            self.close()
            raise AssertionError(f"aeroctl {argv[0]} did not return within {timeout_s} s")
        r = json.loads(line)
        return subprocess.CompletedProcess(argv, r["rc"], r["out"], r["err"])

    def close(self):
        if self.p.poll() is None:
            self.p.stdin.close()
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


def run_py(net: Net, code: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PY, "-c", code],
        capture_output=True,
        text=True,
        env=net.env(),
        preexec_fn=net.preexec(),
        cwd=REPO,
        timeout=timeout_s,
    )


def start_fake_fw(
    net: Net, key_file: Path, log: Path, symlink: Path | None = None, extra: tuple[str, ...] = ()
) -> tuple[Proc, str]:
    argv = [PY, str(FAKE_FW), "--key-file", str(key_file), *extra]
    if symlink:
        argv += ["--symlink", str(symlink)]
    p = Proc(net, argv, log)
    return p, p.wait_for(r"link: (\S+)").group(1)


def require_fw() -> Path:
    """The firmware host build; a clear failure (never a skip) when it is not built."""
    if not FW_BIN.exists():
        raise AssertionError(
            f"{FW_BIN.relative_to(REPO)} is missing: build the firmware host "
            "program (make fw-host) before running the end-to-end ops tests"
        )
    return FW_BIN


def start_real_fw(net: Net, key_file: Path, log: Path, extra=()) -> tuple[Proc, str]:
    argv = [str(require_fw()), "--key-file", str(key_file), "--realtime", *map(str, extra)]
    p = Proc(net, argv, log)
    return p, p.wait_for(r"link: (\S+)").group(1)


# The rig the host firmware simulates in these tests (model file and its generated rig file).
HOST_RIG_ARGS = (
    "--model",
    REPO / "gains" / "models" / "nata-1997.toml",
    "--rig",
    REPO / "build" / "gen" / "rig_config.txt",
)


def start_bridge(net: Net, pty: str, key_file: Path, log: Path) -> Proc:
    """``aeroctl bridge`` on ``pty`` with the rig key (so it sends heartbeats), once connected."""
    br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", pty], log, key_file=key_file)
    br.wait_for("connected to")
    return br


def start_bridge_waiting(net: Net, link: Path, key_file: Path, log: Path) -> Proc:
    """``aeroctl bridge`` on ``link``, a path that does not exist yet (the bridge retries
    opening it every 0.5 s): started before the firmware, it pays its imports while nothing
    runs; :func:`plug` then points ``link`` at the firmware's pty."""
    br = Proc(net, [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", link], log, key_file=key_file)
    br.wait_for("waiting for")
    return br


def plug(link: Path, pty: str, bridge: Proc) -> None:
    """Point ``link`` at ``pty`` (as a udev rule would) and wait until the bridge opened it."""
    link.unlink(missing_ok=True)
    link.symlink_to(pty)
    bridge.wait_for("connected to")


def make_key(path: Path) -> Path:
    sys.path.insert(0, str(REPO / "groundstation"))
    from aeroctl.link import generate_key_file

    generate_key_file(path)
    return path


@contextlib.contextmanager
def private_rig_net(tmp_path: Path):
    """A private LCM network and a rig key (``tmp_path/rig.key``): yields ``(net, key, procs)``;
    the processes appended to ``procs`` are stopped last-started first, then the network closed."""
    net = Net()
    key = make_key(tmp_path / "rig.key")
    procs: list[Proc] = []
    try:
        yield net, key, procs
    finally:
        for p in reversed(procs):
            p.stop()
        net.close()


@contextlib.contextmanager
def fake_fw_and_bridge(tmp_path: Path, extra=()):
    """fake_fw.py with ``extra`` arguments and ``aeroctl bridge`` on its link (``tmp_path/link``)
    in a private LCM network: yields ``dict(net, key, fw, br)``; stops both, the bridge first,
    and closes the network."""
    with private_rig_net(tmp_path) as (net, key, procs):
        fw = Proc(net, [PY, FAKE_FW, "--key-file", key, "--symlink", tmp_path / "link", *extra], tmp_path / "fw.log")
        procs.append(fw)
        fw.wait_for(r"link: (\S+)")
        br = Proc(
            net,
            [PY, "-m", "aeroctl.ops.cli", "bridge", "--port", tmp_path / "link"],
            tmp_path / "bridge.log",
            key_file=key,
        )
        procs.append(br)
        br.wait_for("connected to")
        yield dict(net=net, key=key, fw=fw, br=br)


@contextlib.contextmanager
def real_fw_and_bridge(tmp_path: Path, extra=HOST_RIG_ARGS):
    """The host firmware (``aeroctl-fw``, ``extra`` arguments) and ``aeroctl bridge`` on its pty
    in a private LCM network: yields ``dict(net, key, fw, br)``; stops both, the bridge first,
    and closes the network."""
    with private_rig_net(tmp_path) as (net, key, procs):
        fw, pty = start_real_fw(net, key, tmp_path / "fw.log", extra)
        procs.append(fw)
        br = start_bridge(net, pty, key, tmp_path / "bridge.log")
        procs.append(br)
        yield dict(net=net, key=key, fw=fw, br=br)
