"""`aeroctl flutter` as a user runs it: JSON keys, the PNG, and one-line errors."""

import json
import subprocess
import sys

import pytest

from aeroctl.paths import DEFAULT_MODEL

AEROCTL = [sys.executable, "-m", "aeroctl.cli"]


def run(*args):
    return subprocess.run([*AEROCTL, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_flutter_json_reports_the_flutter_point(tmp_path):
    r = run("flutter", "--json", "--out", str(tmp_path), "--step", "0.25")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["flutter_speed_mps"] == pytest.approx(15.33, abs=0.05)
    assert d["flutter_freq_hz"] == pytest.approx(2.066, abs=0.01)
    assert d["zero_wind_freqs_hz"] == pytest.approx([1.146, 2.446], abs=0.005)
    assert d["unstable_branch"] == "pitch"
    png = tmp_path / "root_locus.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--umin", "-3"], "--umin must be >= 0"),
        (["--umin", "20", "--umax", "10"], "must be below --umax"),
        (["--step", "0"], "--step must be > 0"),
        (["--umax", "nan"], "must be finite"),
        (["--model", "/nonexistent/rig.toml"], "no such file"),
    ],
)
def test_flutter_bad_arguments_give_one_line_error(cli, tmp_path, args, needle):
    r = cli("flutter", "--out", str(tmp_path), *args)
    assert r.returncode != 0
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "root_locus.png").exists()


def test_flutter_bad_model_file_names_the_key(cli, tmp_path):
    bad = tmp_path / "rig.toml"
    bad.write_text(DEFAULT_MODEL.read_text().replace("span_m = 0.6", "span_m = -0.6"))
    r = cli("flutter", "--model", str(bad), "--out", str(tmp_path))
    assert r.returncode == 2
    assert "[geometry] span_m must be > 0" in r.stderr
    assert "Traceback" not in r.stderr
