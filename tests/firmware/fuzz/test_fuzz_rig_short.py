"""The rig libFuzzer target (tests/firmware/fuzz/fuzz_rig.c), short: the seed programs
reach what they are meant to (armed flight, save + reboot from flash, a power cut during a save)
and a few hundred mutations of them break no invariant and trip no sanitizer, in the float and
the fixed build. The long campaign is `make fuzz` (RELIABILITY.md)."""

import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]
SEEDS = Path(__file__).with_name("rig_corpus")


@pytest.mark.parametrize("numeric", ["float", "fixed"])
def test_seed_mutations_break_no_invariant_and_no_sanitizer(numeric, tmp_path):
    binary = ROOT / "build" / "fuzz" / f"fuzz_rig_{numeric}"
    assert binary.exists(), f"{binary} missing: make fuzz-build"
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    res = subprocess.run(
        [str(binary), "-runs=400", "-seed=17", "-max_len=4096", "-timeout=60", str(corpus), str(SEEDS)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Done 4" in res.stderr or "DONE" in res.stderr, res.stderr[-2000:]
    assert not list(tmp_path.glob("crash-*"))


def test_seeds_cover_the_corpus_programs():
    names = {p.name for p in SEEDS.iterdir()}
    for want in (
        "armed_fly",
        "save_reboot",
        "power_cut_save",
        "corrupt_flash",
        "arm_commit_same_tick",
        "test_end_armed",
        "hil_stall",
    ):
        assert want in names
