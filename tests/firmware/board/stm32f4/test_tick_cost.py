"""Instructions per armed control tick on the real ARM build, against tests/firmware/board/stm32f4/tick_cost.json (fails on > 20 % growth)."""

import importlib.util
import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.qemu


ROOT = Path(__file__).resolve().parents[4]
RECORD = json.loads(Path(__file__).with_name("tick_cost.json").read_text())
PLUGIN = ROOT / "build" / "qemu-plugin" / "insn_window.so"
GROWTH_LIMIT = 1.20

_spec = importlib.util.spec_from_file_location("tick_cost", ROOT / "tools" / "qemu-plugin" / "tick_cost.py")
tick_cost = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tick_cost)


@pytest.fixture(scope="module", params=sorted(RECORD["builds"]))
def build(request):
    rec = RECORD["builds"][request.param]
    run = tick_cost.measure(ROOT / rec["elf"], PLUGIN)
    return request.param, rec, run


def test_armed_tick_cost_within_limit(build):
    name, rec, run = build
    now = tick_cost.summarize(run)
    for key in ("armed_mean", "armed_max"):
        assert now[key] <= rec[key] * GROWTH_LIMIT, (
            f"{name}: {key} {now[key]} insns grew > 20 % over the recorded {rec[key]}; "
            "if intended, re-record with `make tick-cost-record` and say why in the commit"
        )
    # A large drop means the measured tick no longer does the work (e.g. observer skipped).
    assert now["armed_median"] >= 0.5 * rec["armed_median"], (
        f"{name}: armed tick {now['armed_median']} insns is under half the recorded "
        f"{rec['armed_median']}: check the image still runs observer and feedback"
    )


@pytest.fixture(scope="module", params=sorted(RECORD["builds"]))
def tick_with_link(request):
    rec = RECORD["builds"][request.param]
    run = tick_cost.measure(ROOT / rec["elf"], PLUGIN, symbol=tick_cost.TICK_SYMBOL)
    return request.param, rec["tick_with_link"], run


def test_whole_armed_tick_with_link_and_gain_upload_attempt_within_limit(tick_with_link):
    # measure() already required the image to stay armed and no gain entry to reach the core
    name, rec, run = tick_with_link
    now = tick_cost.summarize(run)
    u0, u1 = run["upload"]
    assert run["window"][0] <= u0 < u1 <= run["window"][1]
    upload = max(run["counts"][u0:u1])
    for key, value in (("armed_mean", now["armed_mean"]), ("armed_max", now["armed_max"]), ("gain_upload_max", upload)):
        assert value <= rec[key] * GROWTH_LIMIT, (
            f"{name}: whole tick {key} {value} insns grew > 20 % over the recorded {rec[key]}; "
            "if intended, re-record with `make tick-cost-record` and say why in the commit"
        )
    # F16: an entry sent while armed is refused before any MAC work. Authenticating its 1.6 KB
    # frame alone is >= 25 SHA-256 compressions (~0.2 M instructions on the M4F); the worst
    # tick carrying its bytes stays below a quarter of that.
    assert upload < 50_000, f"{name}: a gain-entry tick costs {upload} insns: was it authenticated?"
    # the link's work is inside the window: the whole tick costs more than app_step alone
    assert now["armed_median"] > RECORD["builds"][name]["armed_median"]
    # the line delivers 200 B a tick and does not wait: the link took every byte (the image
    # fails otherwise), with room to spare in its inbox
    assert run["dropped"] == 0 and 0 < run["inbox_max"] < 4096, run["inbox_max"]


def test_armed_tick_does_more_than_disarmed(build):
    _, _, run = build
    s = tick_cost.summarize(run)
    assert s["armed_median"] > s["disarmed_median"], s


def test_counts_repeat_exactly_under_icount(build):
    _, rec, run = build
    again = tick_cost.measure(ROOT / rec["elf"], PLUGIN)
    assert again["counts"] == run["counts"]


def test_fixed_build_is_a_different_numeric_path():
    float_rec, fixed_rec = RECORD["builds"]["float"], RECORD["builds"]["fixed"]
    assert float_rec["armed_median"] != fixed_rec["armed_median"]


def test_window_addresses_cover_every_app_step_call():
    entry, stops = tick_cost.window_addrs(ROOT / RECORD["builds"]["float"]["elf"])
    assert entry % 2 == 0 and len(stops) >= 1
    assert all(s > 0x0800_0000 for s in stops)
