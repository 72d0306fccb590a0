"""Closed-loop scenarios on the firmware host build against hostsim (what make sim shows)."""

import json
from pathlib import Path
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from aeroctl.errors import UserError
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.rigcodegen import write_rig_files
from aeroctl.simrun import (
    PAPER_GAINS,
    RUNNERS,
    SCHEDULE_GAINS,
    Scenario,
    run_scenario,
    runner_columns,
)

H20 = str(GAIN_SETS_DIR / "u19p06-h20.toml")


def run(tmp_path, **kw):
    kw.setdefault("duration_s", 6.0)
    return run_scenario(Scenario(**kw), tmp_path / kw.get("name", "run"))


def test_open_loop_at_16_mps_diverges(tmp_path):
    _, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.01, open_loop=True, duration_s=8.0)
    assert res["verdict"] == "diverged"
    assert res["stall_reached"] or res["stop_reached"]
    assert res["max_abs_flap_deg"] == 0.0
    assert res["dominant_freq_hz"] == pytest.approx(2.1, abs=0.15)


def test_open_loop_below_flutter_decays(tmp_path):
    _, res = run(tmp_path, speed_mps=12.0, ic_h_m=0.01, open_loop=True, duration_s=10.0)
    assert res["verdict"] in ("decayed", "decaying")
    r, _ = run(tmp_path, name="b", speed_mps=12.0, ic_h_m=0.01, open_loop=True, duration_s=10.0)
    h = r["h_m"]
    assert np.max(np.abs(h[-1000:])) < 0.5 * np.max(np.abs(h[:1000]))


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_paper_gains_at_16_mps_decay_from_5_mm(tmp_path, numeric):
    _, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.005, gains=str(PAPER_GAINS), numeric=numeric)
    assert res["verdict"] == "decayed"
    assert res["settling_time_s"] <= 3.0
    assert res["tripped"] is None


def test_paper_gains_saturate_and_trip_cleanly_from_10_mm(tmp_path):
    """A finding, kept as a test: the paper's weights ask ~60 deg of flap for a 10 mm release;
    travel and rate limits lose the loop, and the safety machine trips on stall (a clean trip,
    never a silent divergence)."""
    r, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.01, gains=str(PAPER_GAINS))
    assert res["verdict"] == "tripped"
    assert res["tripped"]["reason"] == "stall"
    # after the trip the flap returns to neutral
    after = r["t_s"] > res["tripped"]["time_s"] + 0.5
    assert np.all(np.abs(r["flap_applied_rad"][after]) < 1e-6)


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_h20_gains_at_16_mps_decay_from_10_mm_within_3_s(tmp_path, numeric):
    _, res = run(tmp_path, speed_mps=16.0, ic_h_m=0.01, gains=H20, numeric=numeric)
    assert res["verdict"] == "decayed"
    assert res["settling_time_s"] <= 3.0
    assert res["max_abs_flap_deg"] < 32.0


def test_schedule_holds_at_31p4_mps(tmp_path):
    _, res = run(tmp_path, speed_mps=31.4, ic_h_m=0.01, gains=str(SCHEDULE_GAINS), duration_s=8.0)
    assert res["verdict"] == "decayed"
    assert res["tripped"] is None


def test_schedule_follows_an_airspeed_ramp(tmp_path):
    r, res = run(tmp_path, profile=[[0.0, 10.0], [8.0, 30.0]], ic_h_m=0.01, gains=str(SCHEDULE_GAINS), duration_s=8.0)
    assert res["tripped"] is None
    assert res["verdict"] == "decayed"
    assert len(set(r["entry"].tolist())) >= 3  # switched entries on the way


def test_nonlinear_cam_open_loop_ends_in_a_limit_cycle(tmp_path):
    _, res = run(tmp_path, speed_mps=15.0, ic_h_m=0.01, open_loop=True, cam="nonlinear", duration_s=15.0)
    assert res["verdict"] == "lco"
    assert 2.0 < res["final_amplitude_alpha_deg"] < 10.0


def test_float_and_fixed_builds_agree(tmp_path):
    a, _ = run(tmp_path, name="f", speed_mps=16.0, ic_h_m=0.01, gains=H20, numeric="float", duration_s=3.0)
    b, _ = run(tmp_path, name="q", speed_mps=16.0, ic_h_m=0.01, gains=H20, numeric="fixed", duration_s=3.0)
    # Stated tolerance: the plant responses differ by less than 2 % of the release amplitude
    # (one 0.016 deg servo step decides differently now and then; the loops are the same).
    assert np.max(np.abs(a["h_m"] - b["h_m"])) < 0.02 * 0.01
    assert np.max(np.abs(a["flap_applied_rad"] - b["flap_applied_rad"])) < math.radians(1.0)


def test_runner_refuses_gains_the_firmware_would_quantise_differently(tmp_path):
    p = tmp_path / "g.toml"  # the TOML the runner also reads (the runner form: test_runner_gains_form.py)
    p.write_bytes(Path(PAPER_GAINS).read_bytes())
    text = p.read_text()
    # the first Phi_q int32 of entry 0: the first number after [entry.quantised] Phi = [ [
    at = text.index("[entry.quantised]")
    m = re.compile(r"Phi = \[\s*\[(-?\d+)").search(text, at)
    v = int(m.group(1))
    p.write_text(text[: m.start(1)] + str(v + 1) + text[m.end(1) :])
    _, rig = write_rig_files(DEFAULT_MODEL, tmp_path)
    r = subprocess.run(
        [
            str(RUNNERS["float"]),
            "--model",
            str(DEFAULT_MODEL),
            "--rig",
            str(rig),
            "--gains",
            str(p),
            "--out",
            str(tmp_path / "o"),
            "--speed",
            "16",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "quantised matrices differ" in r.stderr


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_runner_columns_are_the_columns_of_its_run_files(tmp_path, numeric):
    # the one column list that the QEMU path (aeroctl.target) writes its run files with
    r, _ = run(tmp_path, speed_mps=12.0, ic_h_m=0.01, gains=H20, numeric=numeric, duration_s=0.2)
    cols = runner_columns(r.meta["n_xhat"], numeric)
    assert cols == [(n, r.records.dtype[n].str[1:]) for n in r.records.dtype.names]
    assert [n for n, _ in runner_columns(3)][-13:-10] == ["xhat_0", "xhat_1", "xhat_2"]
    for bad in (["--columns", "0"], ["--columns", "17"], ["--columns", "x"], ["--columns", "4", "--speed", "1"]):
        p = subprocess.run([str(RUNNERS[numeric]), *bad], capture_output=True, text=True)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "--columns" in p.stderr, bad


def test_bad_scenario_is_refused():
    with pytest.raises(UserError, match="airspeed"):
        Scenario(speed_mps=99.0).validate()
    with pytest.raises(UserError, match="cam"):
        Scenario(speed_mps=10.0, cam="wobbly").validate()


@pytest.mark.slow
def test_aeroctl_sim_json_and_files(tmp_path):
    out = tmp_path / "sim"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "aeroctl.cli",
            "sim",
            "--gains",
            H20,
            "--speed",
            "16",
            "--ic",
            "h=0.01,alpha=0",
            "--duration",
            "4",
            "--compare",
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in (
        "verdict",
        "settling_time_s",
        "max_abs_h_m",
        "max_abs_alpha_deg",
        "max_abs_flap_deg",
        "dominant_freq_hz",
        "final_amplitude_h_m",
        "final_amplitude_alpha_deg",
        "files",
    ):
        assert key in d
    assert d["verdict"] == "decayed"
    assert d["open_loop"]["verdict"] == "diverged"
    for key in ("rrd", "response_png", "estimate_png", "run"):
        assert Path(d["files"][key]).stat().st_size > 1000
    from aeroctl.rrd import read_rrd_scalars

    ent = read_rrd_scalars(d["files"]["rrd"])
    assert "plunge/true_mm" in ent and "plunge/estimated_mm" in ent and "safety/state" in ent


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--speed", "-1"], "airspeed must be in"),
        (["--ic", "h=0.2"], "within the 0.04 m travel"),
        (["--ic", "x=1"], "unknown coordinate"),
        (["--gains", "/nonexistent.toml"], "no such file"),
        (["--model", "/nonexistent.toml"], "no such file"),
        (["--profile", "0:a"], "T:U pairs"),
    ],
)
def test_aeroctl_sim_bad_arguments(cli, tmp_path, args, needle):
    r = cli("sim", "--out", str(tmp_path / "o"), *args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
