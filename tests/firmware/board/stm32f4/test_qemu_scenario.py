"""The real ARM ELF in the loop: QEMU + plant server scenarios (aeroctl.target), and the
target-vs-host agreement of the telemetry."""

import subprocess

import numpy as np
import pytest
from aeroctl.errors import UserError
from aeroctl.gainset import load_gainset
from aeroctl.runfile import read_run
from aeroctl.simrun import PAPER_GAINS, Scenario, ensure_runner, runner_args, write_runner_gains
from aeroctl.target import HIL_DECIMATION, run_qemu_scenario

pytestmark = pytest.mark.qemu


DURATION_S = 3.0
TLM = [
    "enc_h_counts",
    "enc_alpha_counts",
    "y_h_m",
    "y_alpha_rad",
    "flap_cmd_rad",
    "flap_applied_rad",
    "pulse_us",
    "safety_state",
    "trip_reason",
]


def scenario(**kw):
    base = dict(name="qemu-paper-16", gains=str(PAPER_GAINS), speed_mps=16.0, ic_h_m=0.005, duration_s=DURATION_S)
    base.update(kw)
    return Scenario(**base)


@pytest.fixture(scope="module")
def closed(tmp_path_factory):
    out = tmp_path_factory.mktemp("qemu-closed")
    return run_qemu_scenario(scenario(), out, forged=[(1.0, "DISARM"), (1.5, "ARM")])


def test_closed_loop_on_the_arm_elf_decays_and_ends_cleanly(closed):
    run, res = closed
    assert res["target"]["qemu_exit"] == 0 and res["target"]["test_end_acked"]
    assert res["verdict"] == "decayed" or res["verdict"] == "decaying", res
    assert res["tripped"] is None
    # armed by the release (arm on release: the first ticks the wing moves) to the end
    armed = np.asarray(run["safety_state"]) == 1
    first = int(np.argmax(armed))
    assert armed[first:].all() and run["t_s"][first] < 0.02, run["t_s"][first]
    h = np.abs(run["h_m"])
    n = len(h)
    assert h[-n // 5 :].max() < 0.3 * h[: n // 5].max()


def test_forged_commands_are_refused_and_counted(closed):
    _, res = closed
    t = res["target"]
    assert len(t["forged_seqs"]) == 2 and t["forged_acked"] == []
    assert t["auth_failure_count"] == 2
    assert t["refused"] == []  # every genuine request was accepted


def test_open_loop_on_the_arm_elf_diverges_or_trips(tmp_path):
    run, res = run_qemu_scenario(scenario(open_loop=True, gains=None), tmp_path)
    assert res["target"]["qemu_exit"] == 0
    assert res["verdict"] in ("diverged", "tripped", "lco") or res["stop_reached"] or res["stall_reached"], res
    h = np.abs(run["h_m"])
    assert h.max() > 0.005


def host_run(sc, out):
    exe = ensure_runner(sc.numeric)
    gains = write_runner_gains(load_gainset(sc.gains), out / "gains.bin")
    from aeroctl.rigcodegen import write_rig_files

    _, rig_txt = write_rig_files(sc.model, out)
    args = runner_args(sc, gains, out, rig_txt) + ["--decimation", str(HIL_DECIMATION)]
    r = subprocess.run(args, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert exe.exists()
    return read_run(out / "run.bin")


def common(a, b):
    ta, tb = a["tick"], b["tick"]
    both = np.intersect1d(ta, tb)
    assert len(both) > 0.9 * min(len(ta), len(tb))
    return np.searchsorted(ta, both), np.searchsorted(tb, both)


def test_fixed_point_target_and_host_telemetry_are_bit_identical(tmp_path):
    sc = scenario(numeric="fixed", duration_s=1.5)
    (tmp_path / "q").mkdir()
    (tmp_path / "h").mkdir()
    qrun, _ = run_qemu_scenario(sc, tmp_path / "q")
    hrun = host_run(sc, tmp_path / "h")
    iq, ih = common(qrun, hrun)
    cols = TLM + [c for c in qrun.records.dtype.names if c.startswith("xhat_")] + ["h_m", "alpha_rad", "beta_rad"]
    for c in cols:
        assert np.array_equal(qrun[c][iq], hrun[c][ih]), c


def test_float_target_and_host_telemetry_agree(tmp_path, closed):
    # Float build: -ffp-contract=off on both; the remaining difference is libm (newlib on
    # the target, glibc on the host), so agreement is within a stated tolerance:
    # 1e-6 m / 1e-6 rad on measurements and observer states, 1e-3 us on the pulse.
    qrun, _ = closed
    hrun = host_run(scenario(), tmp_path)
    iq, ih = common(qrun, hrun)
    for c in ("enc_h_counts", "enc_alpha_counts", "safety_state"):
        assert np.array_equal(qrun[c][iq], hrun[c][ih]), c
    for c in ["y_h_m", "y_alpha_rad", "flap_cmd_rad", "flap_applied_rad"] + [
        c for c in qrun.records.dtype.names if c.startswith("xhat_")
    ]:
        np.testing.assert_allclose(qrun[c][iq], hrun[c][ih], rtol=0, atol=1e-6, err_msg=c)
    np.testing.assert_allclose(qrun["pulse_us"][iq], hrun["pulse_us"][ih], rtol=0, atol=1e-3)


def test_a_guest_that_goes_silent_is_read_over_the_monitor_and_run_again(tmp_path):
    # a torn frame just before tick 3's sensor frame: the first emulation never sees tick 3 and
    # waits for it; its state is read before it is killed, and the rerun gets the clean inputs
    run, res = run_qemu_scenario(scenario(duration_s=0.2), tmp_path, reply_timeout_ms=1500, tear_first_run_at=3)
    t = res["target"]
    assert t["qemu_exit"] == 0 and t["test_end_acked"] and len(run) > 0
    assert len(t["hangs"]) == 1 and "reply to tick 3" in t["hangs"][0], t["hangs"]
    # a guest waiting for bytes: in the board's wait, no byte in USART1 (SR: TXE and TC only)
    assert "in board_stm32f4_wait_link_rx, USART1 SR=000000c0" in t["hangs"][0], t["hangs"]
    text = (tmp_path / "qemu-hang-1.txt").read_text()
    assert "R15=" in text and "0000000040011000:" in text


def test_a_guest_silent_on_its_last_run_is_an_error_naming_its_state(tmp_path, monkeypatch):
    import aeroctl.target

    monkeypatch.setattr(aeroctl.target, "HANG_RERUNS", 0)
    with pytest.raises(UserError, match=r"killed.*reply to tick 3.*guest state in"):
        run_qemu_scenario(scenario(duration_s=0.2), tmp_path, reply_timeout_ms=1500, tear_first_run_at=3)
    assert "board_stm32f4_wait_link_rx" in (tmp_path / "qemu-hang-1.txt").read_text()


def test_unsupported_scenario_is_a_clear_error(tmp_path):
    with pytest.raises(UserError, match="fault injection"):
        run_qemu_scenario(scenario(faults={"gust": [{"t_s": 1, "duration_s": 1, "peak_mps": 1}]}), tmp_path)
