"""Run files, verdicts and rerun recordings on synthetic runs with known answers."""

import numpy as np
import pytest

from aeroctl.analysis import classify, dominant_frequency, settling_time
from aeroctl.errors import UserError
from aeroctl.rrd import read_rrd_scalars, write_run_rrd
from aeroctl.runfile import read_run, write_run


def synth(kind, T=10.0, f=2.0):
    t = np.arange(int(T * 1000)) / 1000.0
    env = {
        "decay": np.exp(-1.5 * t),
        "lco": np.ones_like(t),
        "grow": 0.01 * np.exp(0.8 * t),
        "slow": np.exp(-0.15 * t),
    }[kind]
    h = 0.01 * env * np.cos(2 * np.pi * f * t)
    a = 0.05 * env * np.sin(2 * np.pi * f * t)
    return dict(
        t_s=t,
        tick=np.arange(len(t), dtype=np.uint32),
        h_m=h,
        alpha_rad=a,
        flap_applied_rad=0.2 * a,
        safety_state=np.ones(len(t), dtype=np.uint8),
        trip_reason=np.zeros(len(t), dtype=np.uint8),
    )


def roundtrip(tmp_path, cols, meta=None):
    return read_run(write_run(tmp_path / "run.bin", cols, meta or {}))


@pytest.mark.parametrize("kind,verdict", [("decay", "decayed"), ("grow", "diverged"), ("slow", "decaying")])
def test_verdict_of_known_envelopes(tmp_path, kind, verdict):
    res = classify(roundtrip(tmp_path, synth(kind)))
    assert res["verdict"] == verdict
    assert res["dominant_freq_hz"] == pytest.approx(2.0, abs=0.02)


def test_steady_amplitude_is_an_lco_only_with_a_nonlinearity(tmp_path):
    cols = synth("lco")
    assert classify(roundtrip(tmp_path, cols, {"cam": "nonlinear"}))["verdict"] == "lco"
    # the same motion from a linear run: no nonlinearity can hold it, so it is not an lco
    assert classify(roundtrip(tmp_path, cols, {"cam": "linear"}))["verdict"] != "lco"
    # a linear run whose servo sits at its rate limit in the last quarter can hold one
    cols["plant_flags"] = np.where(cols["t_s"] > 8.0, 1 << 3, 0).astype(np.uint32)
    assert classify(roundtrip(tmp_path, cols, {"cam": "linear"}))["verdict"] == "lco"


@pytest.mark.parametrize("rate", [0.004, 0.02])
def test_slow_growth_near_flutter_is_diverged_not_lco(tmp_path, rate):
    """0.4 %/s: within the +-10 % "steady" band of the last quarter, still growth."""
    t = np.arange(10000) / 1000.0
    cols = synth("lco")
    cols["h_m"] = cols["h_m"] * np.exp(rate * t)
    cols["alpha_rad"] = cols["alpha_rad"] * np.exp(rate * t)
    res = classify(roundtrip(tmp_path, cols, {"cam": "linear"}))
    assert res["verdict"] == "diverged"
    assert res["growth_per_s"] == pytest.approx(rate, abs=0.002)


def test_wing_held_off_centre_by_friction_is_stuck(tmp_path):
    cols = synth("decay")
    t = cols["t_s"]
    off_h, off_a = 0.002, 0.01  # 20 % of the release, frozen from t = 3 s on
    k = t >= 3.0
    cols["h_m"] = np.where(k, off_h, cols["h_m"] + off_h * (1 - np.exp(-t)))
    cols["alpha_rad"] = np.where(k, off_a, cols["alpha_rad"] + off_a * (1 - np.exp(-t)))
    assert classify(roundtrip(tmp_path, cols))["verdict"] == "stuck"


def test_settling_time_definition():
    t = np.arange(1000) / 100.0
    h = np.where(t < 3.0, 1.0, 0.01)
    a = np.where(t < 5.0, 1.0, 0.0)
    assert settling_time(t, h, a) == pytest.approx(5.0)
    assert settling_time(t, np.ones_like(t), a) is None


def test_trip_is_reported_with_reason(tmp_path):
    cols = synth("lco")
    cols["safety_state"][4000:] = 2
    cols["trip_reason"][4000:] = 3
    res = classify(roundtrip(tmp_path, cols, {"trip_reasons": {"3": "stall"}, "fault_state_code": 2}))
    assert res["verdict"] == "tripped"
    assert res["tripped"]["reason"] == "stall"
    assert res["tripped"]["time_s"] == pytest.approx(4.0)


def test_stop_reached_counts_as_diverged(tmp_path):
    cols = synth("decay")
    cols["stop"] = np.zeros(len(cols["t_s"]), dtype=np.uint8)
    cols["stop"][100] = 1
    assert classify(roundtrip(tmp_path, cols))["verdict"] == "diverged"


def test_dominant_frequency_is_interpolated():
    t = np.arange(8000) / 1000.0
    assert dominant_frequency(t, np.sin(2 * np.pi * 2.066 * t)) == pytest.approx(2.066, abs=0.005)


def test_truncated_run_file_keeps_whole_records(tmp_path):
    p = write_run(tmp_path / "run.bin", synth("decay"), {"k": 1})
    data = p.read_bytes()
    p.write_bytes(data[:-5])
    r = read_run(p)
    assert len(r) == 9999
    assert r.meta == {"k": 1}
    assert r["h_m"][-1] == pytest.approx(synth("decay")["h_m"][9998])


@pytest.mark.parametrize(
    "content,needle",
    [(b"", "bad magic"), (b"NOTARUN!xxxx", "bad magic"), (b"AERORUN1\xff\x00\x00\x00{}", "truncated header")],
)
def test_foreign_run_file_is_refused(tmp_path, content, needle):
    p = tmp_path / "x.bin"
    p.write_bytes(content)
    with pytest.raises(UserError, match=needle):
        read_run(p)


@pytest.mark.slow
def test_rrd_roundtrip_preserves_every_sample(tmp_path):
    r = roundtrip(tmp_path, synth("decay", T=3.0))
    write_run_rrd(r, tmp_path / "run.rrd")
    got = read_rrd_scalars(tmp_path / "run.rrd")
    t, v = got["plunge/true_mm"]
    assert len(t) == len(r)
    np.testing.assert_allclose(t, r["t_s"], atol=1e-9)
    np.testing.assert_allclose(v, 1e3 * r["h_m"], rtol=1e-12)
    t, v = got["pitch/true_deg"]
    np.testing.assert_allclose(v, np.degrees(r["alpha_rad"]), rtol=1e-12)
