"""Bad input as a corpus: every verb and module CLI that reads a file or a
number gets damaged, hostile or absurd input (deeply nested TOML, /dev/zero, a folder, binary
junk, 1e300 and NaN in a rig model, untyped scenario values, a duration shorter than one tick,
a binary key file, ...). Each case must end with a non-zero exit code and exactly one line on
stderr, no traceback and no hang. All cases run in one process (bad_input_driver.py) with a
per-case alarm."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from aeroctl.gainset import content_hash, dumps_gainset
from aeroctl.link import generate_key_file

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "gains" / "models" / "nata-1997.toml"
PAPER = REPO / "gains" / "sets" / "paper-19p06.toml"
SCEN = REPO / "tests" / "firmware" / "scenarios" / "paper_2mm.toml"


def _nested(depth: int) -> str:
    return "x = " + "[" * depth + "]" * depth + "\n"


def _model_with(tmp: Path, name: str, table: str, key: str, value: str) -> Path:
    lines = MODEL.read_text().splitlines()
    out, in_table, done = [], False, False
    for ln in lines:
        s = ln.strip()
        if s.startswith("["):
            in_table = s == f"[{table}]"
        if in_table and not done and s.split("=")[0].strip() == key:
            ln = f"{key} = {value}"
            done = True
        out.append(ln)
    assert done, (table, key)
    p = tmp / f"model_{name}.toml"
    p.write_text("\n".join(out) + "\n")
    return p


def _scenario_with(tmp: Path, name: str, key: str, value: str) -> Path:
    lines = [ln for ln in SCEN.read_text().splitlines() if not ln.startswith(f"{key} ")]
    first_table = next(i for i, ln in enumerate(lines) if ln.startswith("["))
    lines.insert(first_table, f"{key} = {value}")
    p = tmp / f"scen_{name}.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _gainset_edit(tmp: Path, name: str, edit) -> Path:
    doc = tomllib.loads(PAPER.read_text())
    edit(doc)
    doc["hash"]["content_sha256"] = content_hash(doc)
    p = tmp / f"gains_{name}.toml"
    p.write_text(dumps_gainset(doc))
    return p


def corpus(tmp: Path) -> list[dict]:
    files = {}
    files["missing"] = tmp / "no-such-file.toml"
    files["folder"] = tmp
    files["dev_zero"] = Path("/dev/zero")
    files["empty"] = tmp / "empty.toml"
    files["empty"].write_text("")
    files["binary"] = tmp / "binary.bin"
    files["binary"].write_bytes(bytes(range(256)) * 16)
    files["utf16"] = tmp / "utf16.toml"
    files["utf16"].write_bytes("name = 'x'\n".encode("utf-16"))
    files["nested_array"] = tmp / "nested.toml"
    files["nested_array"].write_text(_nested(20000))
    files["nested_table"] = tmp / "nested_table.toml"
    files["nested_table"].write_text("x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n")
    files["huge"] = tmp / "huge.toml"
    files["huge"].write_text(("# padding\n" * 600000))
    files["truncated_model"] = tmp / "truncated_model.toml"
    files["truncated_model"].write_text(MODEL.read_text()[: len(MODEL.read_text()) // 2])
    files["truncated_gains"] = tmp / "truncated_gains.toml"
    files["truncated_gains"].write_text(PAPER.read_text()[: len(PAPER.read_text()) // 2])
    generic = list(files)

    models = [
        _model_with(tmp, "1e300", "structure", "pitch_inertia_kg_m2", "1e300"),
        _model_with(tmp, "neg", "structure", "plunge_mass_kg", "-1.0"),
        _model_with(tmp, "nan", "structure", "plunge_stiffness_n_per_m", "nan"),
        _model_with(tmp, "inf", "air", "density_kg_m3", "inf"),
        _model_with(tmp, "str", "geometry", "semichord_m", '"wide"'),
        _model_with(tmp, "array", "geometry", "span_m", "[0.6]"),
        _model_with(tmp, "tiny", "structure", "pitch_inertia_kg_m2", "1e-300"),
        _model_with(tmp, "ea", "geometry", "elastic_axis_a", "1.5"),
        _model_with(tmp, "bool", "structure", "wing_mass_kg", "true"),
        _model_with(tmp, "int_huge", "structure", "plunge_damping_kg_per_s", "9" * 400),
        _model_with(tmp, "poly", "cam", "nonlinear_poly", "[1e300, 1e300]"),
    ]
    scenarios = [
        _scenario_with(tmp, "speed_str", "speed_mps", '"fast"'),
        _scenario_with(tmp, "speed_list", "speed_mps", "[16]"),
        _scenario_with(tmp, "dur_tick", "duration_s", "1e-9"),
        _scenario_with(tmp, "dur_huge", "duration_s", "1e300"),
        _scenario_with(tmp, "dur_neg", "duration_s", "-3.0"),
        _scenario_with(tmp, "ic_list", "ic_h_m", "[0.01]"),
        _scenario_with(tmp, "ic_huge", "ic_h_m", "1e300"),
        _scenario_with(tmp, "gains_int", "gains", "5"),
        _scenario_with(tmp, "model_int", "model", "7"),
        _scenario_with(tmp, "unknown", "colour", '"red"'),
        _scenario_with(tmp, "bool_speed", "speed_mps", "true"),
        _scenario_with(tmp, "faults_str", "faults", '"many"'),
    ]
    gains = [
        _gainset_edit(tmp, "hi40", lambda d: d["entry"][0].__setitem__("airspeed_hi_mps", 40.0)),
        _gainset_edit(tmp, "extra_key", lambda d: d["entry"][0].__setitem__("colour", "red")),
        _gainset_edit(tmp, "q_str", lambda d: d["entry"][0]["q"].__setitem__("phi", "x")),
        _gainset_edit(tmp, "phi_short", lambda d: d["entry"][0].__setitem__("Phi", d["entry"][0]["Phi"][:3])),
        _gainset_edit(tmp, "k_big", lambda d: d["entry"][0].__setitem__("K", [1e300] * len(d["entry"][0]["K"]))),
        _gainset_edit(tmp, "no_entries", lambda d: d.__setitem__("entry", [])),
        _gainset_edit(tmp, "tick_str", lambda d: d["meta"].__setitem__("tick_hz", "fast")),
    ]
    keys = {}
    keys["binary_key"] = tmp / "binary.key"
    keys["binary_key"].write_bytes(os.urandom(64))
    keys["binary_key"].chmod(0o600)
    keys["loose_key"] = tmp / "loose.key"
    generate_key_file(keys["loose_key"])
    keys["loose_key"].chmod(0o644)
    keys["short_key"] = tmp / "short.key"
    keys["short_key"].write_text("abcd\n")
    keys["short_key"].chmod(0o600)
    runs = {}
    runs["empty_run"] = tmp / "run_empty"
    runs["empty_run"].mkdir()
    runs["junk_run"] = tmp / "run_junk"
    runs["junk_run"].mkdir()
    (runs["junk_run"] / "lcm.log").write_bytes(os.urandom(5000))
    (runs["junk_run"] / "telemetry.rrd").write_bytes(os.urandom(5000))
    runs["junk_csv"] = tmp / "junk.csv"
    runs["junk_csv"].write_text("t,h\n1,2,3\nx,y\n")

    C = []

    def add(*argv, timeout_s=45):
        C.append({"argv": [str(a) for a in argv], "timeout_s": timeout_s})

    for name in generic:
        f = files[name]
        add("aeroctl", "flutter", "--model", f)
        add("aeroctl", "closedloop", "--gains", f)
        add("aeroctl", "closedloop", "--gains", PAPER, "--model", f)
        add("aeroctl", "sim", "--scenario", f)
        add("aeroctl", "sim", "--gains", f, "--duration", "0.1")
        add("aeroctl", "sim", "--model", f, "--duration", "0.1")
        add("aeroctl", "design", "--model", f, "--speed", "19", "--out", tmp / "o.toml")
        if name != "empty":  # an empty weights file keeps the defaults: valid
            add("aeroctl", "design", "--weights", f, "--speed", "19", "--out", tmp / "o.toml")
        add("aeroctl", "identify", f)
        add("aeroctl", "plot", f)
        add("aeroctl.keyrecord", f, tmp / "rec.bin")
        add("aeroctl.codegen", f, tmp / "gen.h")
        add("aeroctl.rigcodegen", f, tmp / "gen")
        add("aeroctl", "upload", "--gains", f)
        add("aeroctl", "arm", "--gains", f)
        add("aeroctl", "status", "--key-file", f)
    for f in models:
        add("aeroctl", "flutter", "--model", f)
        add("aeroctl", "design", "--model", f, "--speed", "19", "--out", tmp / "o.toml")
        add("aeroctl", "sim", "--model", f, "--duration", "0.1")
        add("aeroctl.rigcodegen", f, tmp / "gen")
    for f in scenarios:
        add("aeroctl", "sim", "--scenario", f, "--out", tmp / "sim")
    for f in gains:
        add("aeroctl", "closedloop", "--gains", f)
        add("aeroctl", "sim", "--gains", f, "--duration", "0.1")
        add("aeroctl", "upload", "--gains", f)
    for f in keys.values():
        add("aeroctl", "status", "--key-file", f)
        add("aeroctl", "bridge", "--port", "/dev/null", "--key-file", f, "--duration", "1")
        add("aeroctl.keyrecord", f, tmp / "rec.bin")
    for f in runs.values():
        add("aeroctl", "identify", f)
        add("aeroctl", "plot", f)
    # numbers (each out of its verb's range)
    for v in ("1e-9", "0", "-1", "nan", "inf", "1e300"):
        add("aeroctl", "sim", "--duration", v)
        add("aeroctl", "sim", "--servo-hz", v, "--duration", "0.1")
        add("aeroctl", "design", "--tick-hz", v, "--speed", "19", "--out", tmp / "o.toml")
    for v in ("-1", "nan", "inf", "1e300"):
        add("aeroctl", "sim", "--speed", v, "--duration", "0.1")
        add("aeroctl", "flutter", "--step", v)
        add("aeroctl", "design", "--speed", v, "--out", tmp / "o.toml")
    add("aeroctl", "sim", "--ic", "h=1e300", "--duration", "0.1")
    add("aeroctl", "sim", "--ic", "h=nan,alpha=x", "--duration", "0.1")
    add("aeroctl", "sim", "--profile", "0:16,-1:17", "--duration", "0.1")
    add("aeroctl", "sim", "--profile", "garbage", "--duration", "0.1")
    add("aeroctl", "sim", "--substeps", "0", "--duration", "0.1")
    add("aeroctl", "sim", "--substeps", "100000000", "--duration", "0.1")
    add("aeroctl", "design", "--schedule", "1:1e300:1", "--out", tmp / "o.toml")
    add("aeroctl", "design", "--schedule", "5:1:1", "--out", tmp / "o.toml")
    add("aeroctl", "design", "--weight", "h=0", "--speed", "19", "--out", tmp / "o.toml")
    add("aeroctl", "design", "--weight", "nosuch=1", "--speed", "19", "--out", tmp / "o.toml")
    add("aeroctl", "design", "--frac-bits", "phi=99", "--speed", "19", "--out", tmp / "o.toml")
    add("aeroctl", "closedloop", "--gains", PAPER, "--points", "0")
    add("aeroctl", "closedloop", "--gains", PAPER, "--umin", "30", "--umax", "1")
    add("aeroctl", "keygen", "--out", "/dev/null/x")
    add("aeroctl", "log", "--out", "/dev/null/run", "--duration", "1")
    add("aeroctl", "log", "--out", tmp / "lg", "--duration", "-1")
    add("aeroctl", "arm", "--hash", "zz")
    add("aeroctl", "excite", "chirp", "--duration", "1e-9")
    return C


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("badinput")
    cases = corpus(tmp)
    env = dict(os.environ)
    env.pop("AEROCTL_KEY_FILE", None)
    env["AEROCTL_TIMEOUT_S"] = "1"
    env["MPLBACKEND"] = "Agg"
    env["AEROCTL_RETRIES"] = "0"
    env["LCM_DEFAULT_URL"] = "udpm://239.255.76.67:7699?ttl=0"
    env["BAD_INPUT_PROGRESS"] = str(tmp / "progress.txt")
    r = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("bad_input_driver.py"))],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=3600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_every_bad_input_is_one_line_a_nonzero_exit_no_traceback_no_hang(results):
    bad = []
    for res in results:
        why = []
        if res["hang"]:
            why.append("hang")
        if res["traceback"]:
            why.append("traceback: " + res["traceback"].strip().splitlines()[-1])
        elif "Traceback" in res["stderr"]:
            why.append("traceback on stderr")
        if not res["hang"] and not res["traceback"]:
            if not res["rc"]:
                why.append(f"exit {res['rc']}")
            lines = res["stderr"].strip().splitlines()
            if len(lines) != 1:
                why.append(f"{len(lines)} stderr lines: {res['stderr'][-300:]!r}")
        if why:
            bad.append(f"{' '.join(res['argv'])}: {'; '.join(why)}")
    assert not bad, f"{len(bad)} of {len(results)} cases:\n" + "\n".join(bad)
    assert len(results) >= 192
