"""The host runner's fault options (firmware/board/host/sim_opts.c): a malformed fault or one too
many is refused with one line naming the option and what it takes, before anything runs."""

import subprocess

import pytest

from aeroctl.simrun import RUNNERS


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--glitch", "h:1:2"], "--glitch: want CH:T:JUMP:TICKS"),
        (["--glitch", "x:1:2:3"], "--glitch: channel must be h or alpha in 'x:1:2:3'"),
        (["--dropout", "alpha:1"], "--dropout: want CH:T:TICKS"),
        (["--gust", "1:2"], "--gust: want T0:DUR:PEAK_MPS"),
        (["--impulse", "1:2:3"], "--impulse: want T0:DUR:FORCE_N:MOMENT_NM"),
        (["--overrun", "1"], "--overrun: want T:MISSED"),
        (["--overrun", "1:1"] * 17, "--overrun: at most 16"),
        (["--gust", "1:1:1"] * 17, "--gust: at most 16"),
    ],
)
def test_bad_fault_options_are_refused_in_one_line(args, msg):
    exe = RUNNERS["float"]
    assert exe.is_file(), f"{exe} missing: make test builds it"
    r = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r
    assert r.stderr.strip() == f"aeroctl-sim: error: {msg}"
