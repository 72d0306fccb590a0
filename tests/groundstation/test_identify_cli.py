"""`aeroctl identify` on run files and CSV: output, fragment writing, one-line errors."""

import json
import tomllib

import numpy as np
import pytest

from aeroctl.cli import main
from aeroctl.model import load_model
from aeroctl.runfile import write_run
from identify_sim import DECOUPLED, MODEL, rig_file, simulate_decay  # noqa: F401 (fixture)


def cli(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def coulomb_run(tmp_path, rig_file):
    """A plunge-only Coulomb decay (F = 1.5 N) as a run file with the runner's column names."""
    path = rig_file(**{**DECOUPLED, "plunge_coulomb_n": 1.5})
    t, h, al = simulate_decay(path, h0=0.01, duration_s=5.0)
    run = write_run(
        tmp_path / "run.bin", {"t_s": t, "y_h_m": h, "y_alpha_rad": al, "h_m": h, "alpha_rad": al}, {"runner": "test"}
    )
    return path, run


def test_json_output_has_the_estimates_and_the_verdict(capsys, coulomb_run):
    model, run = coulomb_run
    rc, out, _ = cli(capsys, "identify", str(run), "--model", str(model), "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["kind"] == "plunge" and d["damping_model"] == "coulomb"
    assert abs(d["estimates"]["friction.plunge_coulomb_n"] - 1.5) < 0.075
    assert d["axes"]["plunge"]["better"] == "coulomb"
    assert d["axes"]["plunge"]["residual_ratio_linear_over_exponential"] < 0.1


def test_fragment_is_model_file_toml_and_is_not_overwritten_without_force(capsys, coulomb_run, tmp_path):
    model, run = coulomb_run
    frag = tmp_path / "id.toml"
    rc, out, _ = cli(capsys, "identify", str(run), "--model", str(model), "--out", str(frag))
    assert rc == 0 and "Coulomb fits better" in out
    doc = tomllib.loads(frag.read_text())
    assert set(doc) == {"structure", "friction"}
    assert set(doc["friction"]) == {"plunge_coulomb_n"}
    assert abs(doc["friction"]["plunge_coulomb_n"] - 1.5) < 0.075
    # Every key is a key of the model file, in its section: merge it and the model still loads.
    base = tomllib.loads(MODEL.read_text())
    for sec, kv in doc.items():
        for k in kv:
            assert k in base[sec]
    text = MODEL.read_text().replace(
        "plunge_coulomb_n = 0.0", f"plunge_coulomb_n = {doc['friction']['plunge_coulomb_n']}"
    )
    merged = tmp_path / "merged.toml"
    merged.write_text(text)
    assert abs(load_model(merged).plunge_coulomb_n - 1.5) < 0.075
    # No overwrite without --force; the file is left as it was.
    before = frag.read_text()
    rc, _, err = cli(
        capsys, "identify", str(run), "--model", str(model), "--out", str(frag), "--damping-model", "viscous"
    )
    assert rc != 0 and "exists" in err and err.count("\n") == 1
    assert frag.read_text() == before
    rc, _, _ = cli(
        capsys, "identify", str(run), "--model", str(model), "--out", str(frag), "--damping-model", "viscous", "--force"
    )
    assert rc == 0
    assert tomllib.loads(frag.read_text())["friction"]["plunge_coulomb_n"] == 0.0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".id.toml")]


@pytest.mark.slow
def test_csv_input_of_a_coupled_decay(capsys, tmp_path):
    t, h, al = simulate_decay(MODEL, 0.01, 0.05, 12.0)
    csv = tmp_path / "decay.csv"
    np.savetxt(csv, np.column_stack([t, h, al]), delimiter=",", header="t_s,h_m,alpha_rad", comments="")
    rc, out, _ = cli(capsys, "identify", str(csv), "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["kind"] == "coupled"
    assert abs(d["coupled"]["freqs_hz"][0] - 1.146) < 0.01
    assert abs(d["estimates"]["structure.plunge_damping_kg_per_s"] - 27.43) < 0.05 * 27.43


def _csv(tmp_path, text):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize(
    "make,msg",
    [
        (lambda d: str(d / "missing.bin"), "no such file"),
        (lambda d: _csv(d, "t_s,h_m\n0,0\n"), "no column 'alpha_rad'"),
        (lambda d: _csv(d, "t_s,h_m,alpha_rad\n0,0,x\n"), "not a number"),
        (lambda d: _csv(d, "t_s,h_m,alpha_rad\n" + "".join(f"{i * 1e-3},0,0\n" for i in range(100))), "no motion"),
        (
            lambda d: _csv(d, "t_s,h_m,alpha_rad\n" + "".join(f"{(i % 50) * 1e-3},0,0\n" for i in range(100))),
            "not strictly increasing",
        ),
        (lambda d: _csv(d, "t_s,h_m,alpha_rad\n0,0,0\n"), "only 1 samples"),
        (lambda d: str(write_run(d / "r.bin", {"t_s": np.arange(100.0)})), "no column"),
        (
            lambda d: _csv(
                d,
                "t_s,h_m,alpha_rad\n"
                + "".join(
                    f"{i * 1e-3},{0.01 * np.cos(2 * np.pi * 2.4 * i * 1e-3) * np.exp(-i * 1e-3)},0\n"
                    for i in range(600)
                ),
            ),
            "half cycles above",
        ),
    ],
)
def test_bad_input_gives_one_line_error(capsys, tmp_path, make, msg):
    rc, out, err = cli(capsys, "identify", make(tmp_path))
    assert rc != 0
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


def test_coulomb_model_on_a_coupled_record_is_refused(capsys, tmp_path):
    t, h, al = simulate_decay(MODEL, 0.01, 0.05, 5.0)
    run = write_run(tmp_path / "run.bin", {"t_s": t, "h_m": h, "alpha_rad": al})
    rc, _, err = cli(capsys, "identify", str(run), "--damping-model", "coulomb")
    assert rc != 0 and "single-axis record" in err


@pytest.mark.slow
def test_a_run_folder_recorded_by_aeroctl_log_is_identified_like_the_run_file(capsys, coulomb_run, tmp_path):
    # the same decay as the firmware's telemetry in an `aeroctl log` folder (lcm.log)
    import lcm

    from aeroctl.link import load_channels

    model, run = coulomb_run
    from aeroctl.runfile import read_run

    r = read_run(run)
    tlm = load_channels().get("AEROCTL_TELEMETRY").msg_class
    folder = tmp_path / "rig-run"
    folder.mkdir()
    log = lcm.EventLog(str(folder / "lcm.log"), "w", overwrite=True)
    for k, (t, h, a) in enumerate(zip(r["t_s"], r["y_h_m"], r["y_alpha_rad"])):
        m = tlm()
        m.tick, m.time_us, m.y_plunge_m, m.y_pitch_rad, m.safety_state = k + 1, int(round(t * 1e6)), h, a, 0
        log.write_event(int(t * 1e6), "AEROCTL_TELEMETRY", m.encode())
    log.close()
    rc, out, err = cli(capsys, "identify", str(folder), "--model", str(model), "--json")
    assert rc == 0, err
    d = json.loads(out)
    rc2, out2, _ = cli(capsys, "identify", str(run), "--model", str(model), "--json")
    d2 = json.loads(out2)
    # float32 on the wire: the same estimate to a fraction of a percent
    assert abs(d["estimates"]["friction.plunge_coulomb_n"] - d2["estimates"]["friction.plunge_coulomb_n"]) < 0.01
    rc, _, err = cli(capsys, "identify", str(folder), "--model", str(model), "--truth")
    assert rc == 2 and "no true state" in err


def test_a_host_build_log_with_a_jittery_firmware_clock_is_timed_by_the_tick(capsys, coulomb_run, tmp_path):
    """The host build paced to the wall clock stamps telemetry with a PC clock that jitters
    (time_us steps of 0.6-1.6 ms under load); the loop's samples are its ticks, so identify
    must take the time from the tick and give the run file's estimate."""
    import lcm
    import numpy as np

    from aeroctl.link import load_channels
    from aeroctl.runfile import read_run

    model, run = coulomb_run
    r = read_run(run)
    tlm = load_channels().get("AEROCTL_TELEMETRY").msg_class
    folder = tmp_path / "host-run"
    folder.mkdir()
    log = lcm.EventLog(str(folder / "lcm.log"), "w", overwrite=True)
    rng = np.random.default_rng(1)
    t_fw = 0.0
    for k, (h, a) in enumerate(zip(r["y_h_m"], r["y_alpha_rad"])):
        t_fw += 1e-3 * float(rng.uniform(0.6, 1.6))
        m = tlm()
        m.tick, m.time_us, m.y_plunge_m, m.y_pitch_rad = k + 1, int(t_fw * 1e6), h, a
        log.write_event(int(t_fw * 1e6), "AEROCTL_TELEMETRY", m.encode())
    log.close()
    rc, out, err = cli(capsys, "identify", str(folder), "--model", str(model), "--json")
    assert rc == 0, err
    rc2, out2, _ = cli(capsys, "identify", str(run), "--model", str(model), "--json")
    d, d2 = json.loads(out), json.loads(out2)
    assert abs(d["estimates"]["friction.plunge_coulomb_n"] - d2["estimates"]["friction.plunge_coulomb_n"]) < 0.01
