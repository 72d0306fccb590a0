"""The codec links for Cortex-M4 (arm-none-eabi, nano newlib) without any allocator."""

import subprocess

import pytest

from aeroctl.paths import BUILD_DIR

ARM = BUILD_DIR / "protocol" / "arm"
ALLOC = {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_calloc_r", "_realloc_r", "_sbrk"}


def symbols(elf):
    if not elf.exists():
        pytest.fail(f"{elf} missing: run 'make test' (it links the arm probe)")
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.strip()}


def test_arm_codec_links_without_malloc():
    syms = symbols(ARM / "proto_nomalloc.elf")
    # the probe really contains the decoder, dispatcher, encoder and LCM codecs
    for s in (
        "proto_rx_step",
        "proto_dispatch",
        "proto_encode_frame",
        "proto_lcm_decode",
        "aeroctl_msgs_gain_entry_t_decode",
        "aeroctl_msgs_telemetry_t_encode",
        "hmac_sha256",
    ):
        assert s in syms, s
    assert not (syms & ALLOC), sorted(syms & ALLOC)
    assert "malloc" not in (ARM / "proto_nomalloc.map").read_text().split("Linker script")[-1].split()


def test_check_detects_malloc_when_generated_copy_is_used():
    # negative control: the generated *_copy() allocates, and the same check sees it
    assert {"malloc", "free"} <= symbols(ARM / "proto_withcopy.elf")
