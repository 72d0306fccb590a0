"""The runner form of a gain set (firmware/board/host/gainfile.h, aeroctl.simrun.write_runner_gains):
the runner flies the same bits from it as from the TOML file, and refuses a corrupted, truncated,
wrong-version or hand-edited copy in one line, as it refuses a bad TOML."""

import re
import struct
import subprocess
import zlib

import pytest

from aeroctl.errors import UserError
from aeroctl.gainset import load_gainset
from aeroctl.paths import DEFAULT_MODEL, GAIN_SETS_DIR
from aeroctl.rigcodegen import write_rig_files
from aeroctl.simrun import RUNNERS, runner_gains_bytes, runner_model_bytes, write_runner_gains, write_runner_model

SETS = sorted(GAIN_SETS_DIR.glob("*.toml"))
H20 = GAIN_SETS_DIR / "u19p06-h20.toml"
HEADER = 8 + 4 + 4 + 32 + 32 + 4 + 4 + 8  # up to the first entry
ENTRY_HEAD = 3 * 8 + 8 * 4  # airspeeds, formats: then Phi as f64


def _runner(tmp, gains, *extra, numeric="float", speed=None):
    rig = write_rig_files(DEFAULT_MODEL, tmp / "rig")[1]
    gs_speed = speed if speed is not None else 16.0
    args = [str(RUNNERS[numeric]), "--model", str(DEFAULT_MODEL), "--rig", str(rig), "--gains", str(gains)]
    args += ["--speed", repr(gs_speed), "--ic", "0.01,0", "--duration", "0.5", *extra]
    return subprocess.run(args, capture_output=True, text=True, timeout=120)


def _fix_crc(b: bytes) -> bytes:
    return b[:-4] + struct.pack("<I", zlib.crc32(b[:-4]))


@pytest.mark.parametrize("numeric", ["float", "fixed"])
@pytest.mark.parametrize("path", SETS, ids=[p.stem for p in SETS])
def test_the_runner_form_flies_the_same_bits_as_the_toml(tmp_path, path, numeric):
    gs = load_gainset(path)
    e = gs.entries[0]
    speed = e.design_airspeed_mps if e.covers(e.design_airspeed_mps) else e.airspeed_lo_mps
    g = tmp_path / "gains"  # one path for both, so the run files' headers match too
    runs = []
    for form in ("toml", "runner"):
        if form == "toml":
            g.write_bytes(path.read_text().encode())
        else:
            write_runner_gains(gs, g)
            assert g.read_bytes()[:1] == b"\x89"
        out = tmp_path / form
        r = _runner(tmp_path, g, "--out", str(out), numeric=numeric, speed=speed)
        assert r.returncode == 0, r.stderr
        runs.append((out / "run.bin").read_bytes())
    assert runs[0] == runs[1]


def _refused(tmp_path, data: bytes) -> str:
    p = tmp_path / "g.bin"
    p.write_bytes(data)
    r = _runner(tmp_path, p, "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"aeroctl-sim: error: gain file {p} (runner form)"), lines[0]
    return lines[0]


def test_a_corrupted_truncated_or_other_version_runner_form_is_refused(tmp_path):
    good = runner_gains_bytes(H20.read_text().encode())
    flipped = bytearray(good)
    flipped[HEADER + ENTRY_HEAD + 5] ^= 0x10
    assert "corrupted (CRC-32 mismatch)" in _refused(tmp_path, bytes(flipped))
    assert "truncated or extended" in _refused(tmp_path, good[: len(good) // 2])
    assert "truncated" in _refused(tmp_path, good[:10])
    assert "truncated or extended" in _refused(tmp_path, good + b"\0\0\0\0")
    v2 = good[:8] + struct.pack("<I", 2) + good[12:]
    assert "version 2, this runner reads version 1" in _refused(tmp_path, _fix_crc(v2))


def _edit(good: bytes, off: int, fmt: str, value) -> bytes:
    b = bytearray(good)
    struct.pack_into(fmt, b, off, value)
    return _fix_crc(bytes(b))


def test_hand_edited_values_are_checked_as_the_tomls_are(tmp_path):
    # a well-formed file (length and CRC right) is not trusted: every value is checked again
    good = runner_gains_bytes(H20.read_text().encode())
    phi0 = HEADER + ENTRY_HEAD
    (phi,) = struct.unpack_from("<d", good, phi0)
    assert "quantised matrices differ" in _refused(tmp_path, _edit(good, phi0, "<d", phi + 0.01))
    assert "Phi must be finite" in _refused(tmp_path, _edit(good, phi0, "<d", float("nan")))
    assert "q phi must be in 0..31" in _refused(tmp_path, _edit(good, HEADER + 24, "<i", 40))
    assert "n_states must be in 1..16" in _refused(tmp_path, _edit(good, HEADER - 16, "<I", 17))
    assert "needs 1..8 entries" in _refused(tmp_path, _edit(good, HEADER - 12, "<I", 0))
    assert "name must be 1..31 bytes" in _refused(tmp_path, _edit(good, 48 + 31, "<B", ord("x")))
    n = 12
    nq = HEADER + ENTRY_HEAD + 8 * (n * n + 6 * n)  # the first quantised Phi value
    (q,) = struct.unpack_from("<i", good, nq)
    assert "quantised matrices differ" in _refused(tmp_path, _edit(good, nq, "<i", q + 1))
    # an edit inside one entry's bytes that keeps every check (a new, valid set) flies
    two = _edit(good, HEADER + 8, "<d", 19.0)  # airspeed_hi of entry 0, 29.23 -> 19.0
    p = tmp_path / "ok.bin"
    p.write_bytes(two)
    assert _runner(tmp_path, p, "--out", str(tmp_path / "ok"), speed=16.0).returncode == 0


def test_runner_gains_bytes_refuses_what_is_not_a_gain_set():
    with pytest.raises(UserError, match="cannot write the runner form"):
        runner_gains_bytes(b"[meta]\nname = 'x'\n")
    with pytest.raises(UserError, match="cannot write the runner form"):
        runner_gains_bytes(b"\x89\x00not toml")
    with pytest.raises(UserError, match="cannot write the runner form"):
        runner_gains_bytes(b"[meta]\nname = 5\nn_states = 12\ntick_hz = 1000.0\n[[entry]]\n")


def test_the_runner_form_carries_the_set_hash_of_the_toml(tmp_path):
    gs = load_gainset(H20)
    b = write_runner_gains(gs, tmp_path / "g.bin").read_bytes()
    assert b[16:48] == gs.set_hash()
    assert struct.unpack_from("<I", b, 12)[0] == len(b)


# ---- the runner form of the model (hostsim/src/rig_model.hpp, aeroctl.simrun.write_runner_model)


def _model_run(tmp, model, *extra):
    rig = write_rig_files(DEFAULT_MODEL, tmp / "rig")[1]
    args = [str(RUNNERS["float"]), "--model", str(model), "--rig", str(rig), "--open-loop"]
    args += ["--speed", "15", "--ic", "0.01,0", "--duration", "0.5", *extra]
    return subprocess.run(args, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "extra",
    [["--cam", "nonlinear"], ["--cam", "linear", "--friction", "none", "--no-stops"], ["--gust", "0.1:0.2:2"]],
    ids=["nonlinear", "linear", "gust"],
)
def test_the_runner_form_of_the_model_simulates_the_same_bits(tmp_path, extra):
    m = tmp_path / "model"  # one path for both, so the run files' headers match too
    runs = []
    for form in ("toml", "runner"):
        if form == "toml":
            m.write_bytes(DEFAULT_MODEL.read_bytes())
        else:
            write_runner_model(DEFAULT_MODEL, m)
            assert m.read_bytes()[:1] == b"\x89"
        r = _model_run(tmp_path, m, "--out", str(tmp_path / form), *extra)
        assert r.returncode == 0, r.stderr
        runs.append((tmp_path / form / "run.bin").read_bytes())
    assert runs[0] == runs[1]


def _model_refused(tmp_path, data: bytes) -> str:
    p = tmp_path / "m.bin"
    p.write_bytes(data)
    r = _model_run(tmp_path, p, "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert f"model file '{p}' (runner form): " in lines[0], lines[0]
    return lines[0]


def _model_with(pattern: str, repl: str) -> bytes:
    text = DEFAULT_MODEL.read_text()
    edited = re.sub(pattern, repl, text, count=1, flags=re.M | re.S)
    assert edited != text, pattern
    return runner_model_bytes(edited.encode())


def test_a_bad_runner_form_of_the_model_is_refused_in_one_line(tmp_path):
    good = runner_model_bytes(DEFAULT_MODEL.read_bytes())
    flipped = bytearray(good)
    flipped[40] ^= 0x01
    assert "corrupted (CRC-32 mismatch)" in _model_refused(tmp_path, bytes(flipped))
    assert "truncated or extended" in _model_refused(tmp_path, good[:-9])
    v9 = good[:8] + struct.pack("<I", 9) + good[12:]
    assert "version 9, this build reads version 1" in _model_refused(tmp_path, _fix_crc(v9))
    # well-formed but edited: the TOML's checks and messages
    m = _model_refused(tmp_path, _model_with(r"^semichord_m = \S+", "semichord_m = -0.1"))
    assert m.endswith("key [geometry] semichord_m: must be > 0")
    m = _model_refused(tmp_path, _model_with(r"^damping_ratio = \S+", 'damping_ratio = "high"'))
    assert m.endswith("key [servo] damping_ratio: must be a number")
    m = _model_refused(
        tmp_path, _model_with(r"^nonlinear_poly = [^\n]*", "nonlinear_poly = [" + ", ".join(["1.0"] * 17) + "]")
    )
    assert m.endswith("key [cam] nonlinear_poly: must have 1..16 entries")
    m = _model_refused(tmp_path, _model_with(r"^\[aero\].*?(?=^\[servo\])", ""))
    assert m.endswith("missing table [aero] (needed for key jones_amplitudes)")
    m = _model_refused(tmp_path, _model_with(r"^plunge_m_per_count = [^\n]*\n", ""))
    assert m.endswith("missing key [encoders] plunge_m_per_count")
    with pytest.raises(UserError):
        runner_model_bytes(b"not = [toml")
