"""aeroctl sweep and aeroctl montecarlo: grids and random draws over every core or a
Dask cluster, verdict map PNG, table and JSON; bad input gives one line and exit 2."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import warnings

import re

import pytest

from aeroctl.campaign import parse_range, perturbed_model, run_campaign, sweep_scenarios
from aeroctl.errors import UserError
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.simrun import Scenario, run_batch

H20 = str(GAIN_SETS_DIR / "u19p06-h20.toml")


def aeroctl(*args):
    return subprocess.run([sys.executable, "-m", "aeroctl", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_sweep_json_maps_each_grid_point_to_its_verdict(tmp_path):
    r = aeroctl(
        "sweep",
        "--speeds",
        "12,27",
        "--amplitudes",
        "0.002,0.015",
        "--duration",
        "3",
        "--out",
        str(tmp_path),
        "--json",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    runs = {(x["speed_mps"], x["ic_h_m"]): x["verdict"] for x in doc["runs"]}
    assert set(runs) == {(12.0, 0.002), (12.0, 0.015), (27.0, 0.002), (27.0, 0.015)}
    # below flutter with the set it decays; at 27 m/s from 15 mm the servo saturates and it trips
    assert runs[(12.0, 0.002)] == "decayed" and runs[(27.0, 0.015)] == "tripped"
    assert sum(doc["summary"]["verdicts"].values()) == 4
    png = tmp_path / "verdict_map.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "results.json").read_text())["summary"] == doc["summary"]


@pytest.mark.slow
def test_sweep_table_names_every_verdict_letter(tmp_path):
    r = aeroctl(
        "sweep",
        "--speeds",
        "12:16:4",
        "--amplitudes",
        "0.004",
        "--duration",
        "2",
        "--open-loop",
        "--out",
        str(tmp_path),
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    assert "h [mm] \\ U [m/s]" in r.stdout and "decayed" in r.stdout and "runs/s" in r.stdout


@pytest.mark.slow
def test_montecarlo_spreads_the_model_keys_it_is_given(tmp_path):
    r = aeroctl(
        "montecarlo",
        "--runs",
        "6",
        "--speed",
        "14:18",
        "--amplitude",
        "0.005:0.01",
        "--spread",
        "pitch_stiffness_nm_per_rad=20%",
        "--duration",
        "2",
        "--out",
        str(tmp_path),
        "--json",
        "--no-progress",
        "--workers",
        "2",
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert len(doc["runs"]) == 6 and doc["spreads"] == {"pitch_stiffness_nm_per_rad": 0.2}
    ks = [x["params"]["pitch_stiffness_nm_per_rad"] for x in doc["runs"]]
    assert all(3.43 * 0.8 <= k <= 3.43 * 1.2 for k in ks) and len(set(ks)) == 6
    assert all(14 <= x["speed_mps"] <= 18 and 0.005 <= x["ic_h_m"] <= 0.01 for x in doc["runs"])
    assert len(list((tmp_path / "models").glob("*.toml"))) == 6


@pytest.mark.parametrize(
    "args, message",
    [
        (["sweep", "--speeds", "10:5:1"], "--speeds: want A:B:STEP"),
        (["sweep", "--speeds", "70"], "airspeeds must be in [0, 60]"),
        (["sweep", "--amplitudes", "x"], "--amplitudes: want A:B:STEP"),
        (["sweep", "--gains", "nope.toml"], "--gains nope.toml: no such file"),
        (["montecarlo", "--spread", "no_such_key=10%"], "no numeric line 'no_such_key = ...'"),
        (["montecarlo", "--spread", "pitch_stiffness_nm_per_rad=150%"], "spread must be in [0, 100)"),
        (["montecarlo", "--speed", "20:10"], "--speed: want 0 <= A <= B <= 60"),
        (["montecarlo", "--speed", "10:20:30"], "--speed: want 0 <= A <= B <= 60"),
        (["montecarlo", "--amplitude", "a:b"], "--amplitude: want A:B (or one value)"),
        (["montecarlo", "--noise", "nan"], "--noise: want 0 <= A <= B <= 1000"),
    ],
)
def test_campaign_bad_input_is_one_line_and_exit_2(cli, tmp_path, args, message):
    r = cli(*args, "--out", str(tmp_path), "--no-progress")
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


def test_parse_range_and_model_perturbation():
    assert parse_range("1:2:0.5", "x") == [1.0, 1.5, 2.0]
    assert parse_range("3,1,2", "x") == [1.0, 2.0, 3.0]
    with pytest.raises(UserError):
        parse_range("nan", "x")
    text = DEFAULT_MODEL.read_text()
    out = perturbed_model(text, {"pitch_stiffness_nm_per_rad": 3.5})
    assert "pitch_stiffness_nm_per_rad = 3.5    # k_alpha" in out
    assert out.replace("3.5    # k_alpha", "3.43    # k_alpha") == text


@pytest.mark.slow
def test_the_same_campaign_on_a_local_dask_cluster_gives_the_same_results():
    pytest.importorskip("distributed")
    base = Scenario(gains=H20, cam="nonlinear", duration_s=2.0, speed_mps=0.0)
    scs = sweep_scenarios(base, [14.0, 22.0, 27.0], [0.004, 0.016])
    local = run_campaign(scs, workers=2, progress=False, chunk_runs=2)
    # Another cluster (a second `make test`, a user's notebook) holds Dask's default HTTP port:
    # ours must not reach for it (it warned "Port 8787 is already in use" and moved).
    held = socket.socket()
    try:
        held.bind(("127.0.0.1", 8787))
        held.listen()
    except OSError:
        pass  # someone else holds it: the same situation
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            dask = run_campaign(scs, workers=2, dask="local", progress=False, chunk_runs=2)
    finally:
        held.close()
    assert not [w for w in seen if "8787" in str(w.message)]
    assert [r["verdict"] for r in dask] == [r["verdict"] for r in local]
    assert [r["max_abs_h_m"] for r in dask] == [r["max_abs_h_m"] for r in local]
    assert [r["scenario"] for r in dask] == [sc.name for sc in scs]
    # and the campaign is the batch: one scenario's figures equal its own batch call
    assert run_batch([scs[3]])[0]["max_abs_alpha_deg"] == local[3]["max_abs_alpha_deg"]


def test_campaign_noise_is_two_counts_in_range():
    from aeroctl.verbs.campaign import _noise

    assert _noise("1,0.5") == (1.0, 0.5)
    for bad, message in (
        ("1", "two numbers in [0, 100]"),
        ("1,200", "two numbers in [0, 100]"),
        ("1,nan", "two numbers in [0, 100]"),
        ("1;1", "want NH,NA counts"),
    ):
        with pytest.raises(UserError, match=re.escape(message)):
            _noise(bad)
