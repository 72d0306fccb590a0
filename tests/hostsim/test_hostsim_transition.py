"""The plant's RK4 step as cached transition matrices (the default) against the same step
through the right-hand side's four stages (rk4_stages=1): the same trajectory to rounding, on
the steps where the transition applies and across the steps where it does not (servo limits,
friction sticks, gusts, airspeed ramps, impulses, hands)."""

import numpy as np
import pytest

from hostsim_util import write_model
from hostsim import FLAG_STICK_PITCH, FLAG_STICK_PLUNGE, Plant


def released(model, **config):
    """A plant at 20 m/s, nonlinear cam, released from 10 mm of plunge."""
    p = Plant(model, nonlinear_cam=1, **config)
    p.set_airspeed(20.0)
    x = np.zeros(12)
    x[0] = 0.01
    p.set_state(x)
    return p


def fly(model, n, setup=None, pulse=None, **config):
    """n ticks from a 10 mm release at 20 m/s; the servo pulse of tick k is pulse(k)."""
    p = released(model, **config)
    if setup:
        setup(p)
    X = np.zeros((n, 12))
    for k in range(n):
        if pulse:
            p.write_pulse_us(pulse(k))
        p.step()
        X[k] = p.state()
    return X, p.transition_steps(), p.latched_flags()


def square(amp_us, period):
    return lambda k: 1500.0 + (amp_us if (k // period) % 2 else -amp_us)


CASES = {
    # servo inside its limits: every step by the transition
    "free": dict(pulse=square(20.0, 70)),
    # full-travel steps: the servo hits its rate limit, those steps take the four stages
    "servo-limits": dict(pulse=square(400.0, 300)),
    # Coulomb friction that sticks the wing near rest: stuck steps and refined ticks
    "friction": dict(pulse=square(5.0, 90), model=dict(plunge_coulomb_n=4.0, pitch_coulomb_nm=0.04)),
    # an airspeed ramp, then constant: the transition only once the airspeed holds
    "ramp": dict(setup=lambda p: p.set_airspeed_profile([0.0, 0.8, 10.0], [15.0, 20.0, 20.0])),
    # an impulse and a hand: off the transition while they act
    "impulse-hand": dict(setup=lambda p: (p.add_impulse(0.5, 0.01, 3.0, 0.05), p.add_hand(1.0, 0.1, 0.2, 0.005, 0.0))),
    # a gust: its lag states are outside the transition, so none of it
    "gust": dict(setup=lambda p: p.add_gust(0.3, 0.2, 1.0)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_transition_is_the_rk4_step_to_rounding(tmp_path, model_path, case):
    c = dict(CASES[case])
    model = write_model(tmp_path, **c.pop("model")) if "model" in c else model_path
    n = 2500
    fast, n_fast, flags = fly(model, n, rk4_stages=0, **c)
    ref, n_ref, _ = fly(model, n, rk4_stages=1, **c)
    assert n_ref == 0
    d = np.abs(fast - ref)
    # far below one encoder count (1e-5 m, 6.3e-4 rad)
    assert d[:, :2].max() < 1e-12, d[:, :2].max()  # 1e-7 of a plunge count
    assert d.max() < 1e-9, d.max()
    assert np.abs(ref).max() > 1e-3  # the wing moved
    assert np.all(np.isfinite(fast))
    if case == "gust":
        assert n_fast == 0
        assert np.array_equal(fast, ref)
    else:
        # the transition ran (the rounding differs somewhere) on many sub-steps (a friction
        # event redoes its tick in 4)
        assert n_fast > 0.2 * n, n_fast
        assert not np.array_equal(fast, ref)
        if case == "friction":
            assert flags & (FLAG_STICK_PLUNGE | FLAG_STICK_PITCH)
        elif case != "free":
            assert n_fast < n


def test_transition_off_in_steps_that_need_the_stages(model_path):
    """A full-travel flap command rate-limits the servo: those steps are not transition steps,
    a small one never does."""
    _, small, _ = fly(model_path, 600, pulse=square(20.0, 70))
    _, big, _ = fly(model_path, 600, pulse=square(400.0, 300))
    assert small == 600
    assert big < 600 - 20


def fly_ticks(model, n, pulse, general, speeds=None, **config):
    """fly() with the encoder counts and step flags of every tick. general: a zero impulse long
    after the run, which never acts but takes every tick off the plant's common-tick path
    (fast_tick) onto the general sub-step loop, with the same arithmetic. speeds: {tick:
    airspeed} set before those ticks (the transition is then rebuilt)."""
    p = released(model, **config)
    if general:
        p.add_impulse(1e6, 1.0, 0.0, 0.0)
    X, E, F = np.zeros((n, 12)), np.zeros((n, 2), dtype=int), np.zeros(n, dtype=np.uint32)
    for k in range(n):
        if speeds and k in speeds:
            p.set_airspeed(speeds[k])
        p.write_pulse_us(pulse(k))
        p.step()
        X[k], E[k], F[k] = p.state(), p.encoders(), p.flags()
    return X, E, F, p.transition_steps(), p.latched_flags()


@pytest.mark.parametrize(
    "case",
    [
        dict(pulse=square(20.0, 70)),
        dict(pulse=square(400.0, 300)),  # the servo at its rate limit: ticks off the transition
        # friction that reverses and sticks: ticks redone in finer sub-steps
        dict(pulse=square(5.0, 90), model=dict(plunge_coulomb_n=4.0, pitch_coulomb_nm=0.04)),
        dict(pulse=square(5.0, 90), model=dict(pitch_coulomb_nm=0.04)),
        dict(pulse=square(400.0, 300), model=dict(plunge_travel_m=0.006)),  # the plunge stop
        # the airspeed set anew while the wing moves: the common tick only once the transition
        # and the loads are built for it again
        dict(pulse=square(20.0, 70), speeds={600: 18.0, 1200: 18.0, 1500: 21.0}),
    ],
    ids=["free", "servo-limits", "friction", "pitch-friction", "stops", "speed-change"],
)
def test_common_tick_path_is_the_general_step_bit_for_bit(tmp_path, model_path, case):
    c = dict(case)
    model = write_model(tmp_path, **c.pop("model")) if "model" in c else model_path
    fast = fly_ticks(model, 2500, general=False, **c)
    ref = fly_ticks(model, 2500, general=True, **c)
    for a, b in zip(fast, ref):
        assert np.array_equal(a, b)
    assert np.abs(ref[0][:, :2]).max() > 1e-3  # the wing moved


FLY_SCRIPT = """
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_hostsim_transition import CASES, fly
from hostsim_util import write_model
from pathlib import Path
out = Path(sys.argv[2])
for case in ("free", "servo-limits", "friction"):
    c = dict(CASES[case])
    model = write_model(out, name=case + ".toml", **c.pop("model")) if "model" in c else sys.argv[3]
    X, n, _ = fly(model, 2000, **c)
    np.save(out / (case + ".npy"), X)
    (out / (case + ".n")).write_text(str(n))
"""


@pytest.mark.slow
def test_transition_has_the_same_bits_without_the_fma_instruction(tmp_path, model_path):
    """The transition's fused multiply-adds are explicit fma calls: hostsim with its transition
    built for the baseline alone (libm's fma, exactly rounded like the instruction) flies the
    same bits as the library the build uses (whose FMA clone runs where the CPU has FMA), with
    the transition running, also through friction's refined sub-steps and the servo limits."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from hostsim_util import REPO

    lib = tmp_path / "libhostsim-nofma.so"
    srcs = sorted(str(p) for p in (REPO / "hostsim" / "src").glob("*.cpp"))
    flags = ["-std=c++17", "-ffp-contract=off", "-mno-fma", "-DHOSTSIM_TRANSITION_TARGET=", "-fPIC", "-O3", "-shared"]
    inc = ["-I" + str(REPO / "hostsim" / "include"), "-isystem", "/usr/include/eigen3"]
    subprocess.run(["g++", *flags, *inc, *srcs, "-o", str(lib)], check=True, cwd=REPO)
    runs = {}
    for name, env_lib in (("nofma", str(lib)), ("build", str(REPO / "build" / "host" / "libhostsim.so"))):
        d = tmp_path / name
        d.mkdir()
        env = dict(os.environ, HOSTSIM_LIB=env_lib)
        here = str(Path(__file__).resolve().parent)
        subprocess.run([sys.executable, "-c", FLY_SCRIPT, here, str(d), str(model_path)], check=True, env=env)
        runs[name] = d
    for case in ("free", "servo-limits", "friction"):
        a, b = (np.load(runs[k] / (case + ".npy")) for k in ("nofma", "build"))
        assert np.array_equal(a, b), (case, np.abs(a - b).max())
        assert int((runs["build"] / (case + ".n")).read_text()) > 200, case  # the transition ran
        assert np.abs(b[:, :2]).max() > 1e-3
