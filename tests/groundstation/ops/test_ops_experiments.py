"""The paper's three experiments (A: control into a growing oscillation, B: armed at the
release, C: armed before a kick and a hand's push) run exactly as groundstation/README.md writes them:
its recipe block is read from the README and executed command after command (the firmware,
bridge and logger in their own "terminals", the rest at the firmware times the README gives),
at 16 m/s and at 25 m/s, on the host firmware through the bridge with the logger recording.
Each experiment must end decayed, nothing may trip, and the firmware must never restart.

Fails (never skips) when the firmware host build is missing.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ops_harness import PY, REPO, Net, Proc, make_key, require_fw

pytestmark = pytest.mark.realtime

README = REPO / "groundstation" / "README.md"
CLOCK = """
import sys, time
from aeroctl.link import load_channels
from aeroctl.ops.bus import open_lcm
cls = load_channels().get("AEROCTL_TELEMETRY").msg_class
lc = open_lcm(None)
last = [0.0]
def on(ch, data):
    now = time.monotonic()
    if now - last[0] >= 0.05:
        last[0] = now
        print(cls.decode(data).tick, flush=True)
lc.subscribe("AEROCTL_TELEMETRY", on)
while True:
    lc.handle_timeout(200)
"""


def recipe() -> tuple[list[str], dict[str, dict[str, str]]]:
    """The README's experiments recipe: its lines, and the variable sets for 16 and 25 m/s."""
    text = README.read_text()
    m = re.search(r"<!-- recipe: experiments -->\s*```sh\n(.*?)```", text, re.S)
    assert m, "groundstation/README.md has no '<!-- recipe: experiments -->' sh block"
    lines = [ln.rstrip() for ln in m.group(1).splitlines() if ln.strip()]
    sets = {}
    for ln in lines:
        body = ln.lstrip("# ").strip()
        if re.match(r"^U=\d+ ", body):
            vs = dict(kv.split("=", 1) for kv in shlex.split(body))
            sets[vs["U"]] = vs
    assert set(sets) == {"16", "25"}, f"recipe variable lines for 16 and 25 m/s, got {sorted(sets)}"
    return lines, sets


class Terminal(Proc):
    """A recipe line run in its own "terminal": bash, the recipe's variables, the work folder."""

    def __init__(self, net: Net, cmd: str, log: Path, env: dict, cwd: Path):
        self.log = log
        self.f = open(log, "w")
        self.p = subprocess.Popen(
            ["bash", "-c", f"exec {cmd}"],
            stdout=self.f,
            stderr=subprocess.STDOUT,
            env=env,
            preexec_fn=net.preexec(),
            cwd=cwd,
            start_new_session=True,
        )


def _now_s(clock: Proc) -> float:
    ticks = clock.text().split()
    return int(ticks[-1]) / 1000.0 if ticks else 0.0


def _wait_until(clock: Proc, t_s: float, fw: Proc) -> None:
    end = time.monotonic() + t_s + 120.0
    while _now_s(clock) < t_s:
        assert fw.p.poll() is None, f"the firmware exited:\n{fw.text()[-2000:]}"
        assert time.monotonic() < end, f"firmware time never reached {t_s} s"
        time.sleep(0.05)


def run_recipe(tmp: Path, speed: str) -> dict:
    """Execute the recipe at one speed; returns what happened."""
    require_fw()
    lines, sets = recipe()
    var = sets[speed]
    net = Net()
    key = make_key(tmp / "rig.key")
    work = tmp / "work"
    work.mkdir()
    for d in ("build", "gains"):
        (work / d).symlink_to(REPO / d)
    env = dict(net.env(key), **var)
    env["PATH"] = f"{REPO / '.venv' / 'bin'}{os.pathsep}{env['PATH']}"
    procs: dict[str, Proc] = {}
    outputs: list[tuple[str, float, subprocess.CompletedProcess]] = []
    pty = None
    clock = None
    background_next = None
    try:
        for ln in lines:
            if ln.startswith("#"):
                c = ln.lstrip("# ").strip()
                if m := re.match(r"terminal (\d)\b", c):
                    background_next = m.group(1) if m.group(1) != "4" else None
                if m := re.search(r"at t = (\S+) s", c):
                    v = m.group(1)
                    _wait_until(clock, float(var[v[1:]] if v.startswith("$") else v), procs["1"])
                continue
            if re.match(r"^U=\d+ ", ln):
                continue  # the variables: set in env above
            cmd = ln.replace("/dev/pts/N", pty or "/dev/pts/N")
            if background_next:
                p = Terminal(net, cmd, tmp / f"terminal{background_next}.log", env, work)
                procs[background_next] = p
                if background_next == "1":
                    pty = p.wait_for(r"link: (\S+)").group(1)
                    clock = Proc(net, [PY, "-c", CLOCK], tmp / "clock.log")
                if background_next == "2":
                    p.wait_for("connected to")
                if background_next == "3":
                    p.wait_for(r"log: +\d", timeout_s=60)
                background_next = None
                continue
            t0 = _now_s(clock) if clock else 0.0
            r = subprocess.run(
                ["bash", "-c", cmd],
                capture_output=True,
                text=True,
                env=env,
                preexec_fn=net.preexec(),
                cwd=work,
                timeout=180,
            )
            outputs.append((cmd, t0, r))
            assert r.returncode == 0, f"'{cmd}' at t = {t0:.1f} s exited {r.returncode}:\n{r.stdout}\n{r.stderr}"
        # "then Ctrl-C in terminals 3 and 1": the firmware must still be the one started
        fw_alive = procs["1"].p.poll() is None
        status = json.loads(
            subprocess.run(
                [str(REPO / ".venv" / "bin" / "aeroctl"), "status", "--json"],
                capture_output=True,
                text=True,
                env=env,
                preexec_fn=net.preexec(),
                cwd=work,
                timeout=60,
            ).stdout
        )
        for name in ("3", "1"):
            procs[name].stop(signal.SIGINT, timeout_s=20)
    finally:
        for p in list(procs.values()) + ([clock] if clock else []):
            p.stop()
        net.close()
    return {"work": work, "outputs": outputs, "fw_alive": fw_alive, "status": status, "fw_log": procs["1"].text()}


def _window(run, t0: float, t1: float):
    t = np.asarray(run["tick"], dtype=float) / 1000.0
    return (t >= t0) & (t < t1)


@pytest.mark.parametrize("speed", ["16", "25"])
def test_readme_experiments_recipe_runs_as_written(speed, tmp_path):
    from aeroctl.ops.runlog import load_recorded_run

    res = run_recipe(tmp_path, speed)
    assert res["fw_alive"], f"the firmware died during the run:\n{res['fw_log'][-2000:]}"
    st = res["status"]
    assert (st["state"], st["trip_reason"], st["arm_on_release"]) == ("armed", "none", "armed"), st
    # every status the recipe asked for printed names, never a raw code or bit mask
    for cmd, t, r in res["outputs"]:
        if cmd.strip() == "aeroctl status":
            assert "state" in r.stdout and "0x" not in r.stdout, r.stdout
    run_dir = res["work"] / "runs" / f"experiments-{speed}"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["telemetry"]["restarts"] == 0, summary
    run = load_recorded_run(run_dir)
    h = np.abs(np.asarray(run["y_h_m"]))
    a = np.degrees(np.abs(np.asarray(run["y_alpha_rad"])))
    state = np.asarray(run["safety_state"])
    trip = np.asarray(run["trip_reason"])
    if trip.any():
        k = int(np.argmax(trip != 0))
        raise AssertionError(f"tripped: reason {int(trip[k])} at t = {run['tick'][k] / 1000.0:.3f} s")
    ARMED = 1
    # A: the kick grew the oscillation while disarmed, control brought it down
    grow = _window(run, 10.0, float(recipe()[1][speed]["ARM_A"]))
    assert (state[grow] == 0).all() and h[grow].max() > 2e-5, "A: no motion before arming"
    t_s = np.asarray(run["tick"], dtype=float) / 1000.0
    on = t_s[(t_s > 10.0) & (state == ARMED)].min()
    assert on < 16.0, f"A: armed only at {on:.2f} s"
    # each experiment ends decayed (the second before the next one starts), armed
    for name, (t0, t1) in {
        "A": (17.0, 18.0),
        "C kick": (25.0, 26.0),
        "C push": (32.0, 33.0),
        "B": (49.0, 50.0),
    }.items():
        w = _window(run, t0, t1)
        assert w.sum() > 50, f"{name}: no telemetry in {t0}-{t1} s"
        assert (state[w] == ARMED).all(), f"{name}: not armed at {t0}-{t1} s"
        assert h[w].max() < 3e-4 and a[w].max() < 0.15, (
            f"{name}: not decayed at {t0}-{t1} s: |h| {h[w].max() * 1e3:.2f} mm, |alpha| {a[w].max():.2f} deg"
        )
    # C: the kick really moved the armed wing, and the hand pushed and held it armed (10 mm,
    # -2 deg from 26.3 s to its release at 28.3 s)
    assert h[_window(run, 20.0, 21.0)].max() > 5e-4
    hand = _window(run, 26.5, 28.2)
    assert (state[hand] == ARMED).all(), "C: not armed while the hand held the wing"
    assert h[hand].min() > 8e-3 and a[hand].min() > 1.5, (
        f"C: the hand did not hold the wing: |h| {h[hand].min() * 1e3:.2f} mm, |alpha| {a[hand].min():.2f} deg"
    )
    # B: disarmed while held, armed by the release (42.3 s), not before
    t = np.asarray(run["tick"], dtype=float) / 1000.0
    off = t[(t > 33.0) & (state == 0)].min()  # the disarm (the verb's own latency after 33 s)
    assert off < 37.0, f"B: disarmed only at {off:.2f} s"
    held = (t >= off) & (t < 42.25)
    assert (state[held] == 0).all(), "B: armed before the release"
    first = t[(t > 42.0) & (state == ARMED)].min()
    assert 42.3 <= first < 42.4, f"B: armed at {first:.3f} s, the release is at 42.3 s"
