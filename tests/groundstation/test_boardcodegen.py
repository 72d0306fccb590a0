"""Board profiles: every board file renders, and a clock tree, pin or layout outside the part's limits is refused."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from aeroctl import boardcodegen

ROOT = Path(__file__).resolve().parents[2]
BOARDS_DIR = ROOT / "firmware/board/stm32f4/boards"
BOARDS = sorted(BOARDS_DIR.glob("*.toml"))


def test_there_are_at_least_two_buyable_boards_besides_the_emulated_one():
    names = {p.stem for p in BOARDS}
    assert {"netduinoplus2", "f4-discovery", "feather-f405"} <= names


@pytest.mark.parametrize("path", BOARDS, ids=lambda p: p.stem)
def test_every_board_file_renders_a_168_mhz_profile_named_like_its_file(path, tmp_path):
    h, ld = boardcodegen.write_board_files(path, tmp_path)
    text = h.read_text()
    assert f'#define BOARD_PROFILE_NAME "{path.stem}"' in text
    assert "#define BOARD_SYSCLK_HZ 168000000u" in text and "#define BOARD_FLASH_WAIT_STATES 5u" in text
    assert "INCLUDE" not in ld.read_text() and "_gain_slot_a = 0x08004000;" in ld.read_text()
    assert boardcodegen.render_header(path) == text, "deterministic"


@pytest.mark.parametrize("path", BOARDS, ids=lambda p: p.stem)
def test_every_board_has_its_pin_table_in_the_board_readme(path):
    readme = (ROOT / "firmware/board/stm32f4/README.md").read_text()
    b, _ = boardcodegen.read_board(path)
    section = readme.split(f"`{b['name']}`", 1)
    assert len(section) == 2, f"README has no pin table for {b['name']}"
    table = section[1][:2500]
    for key, (_port, _pin, af, name) in b["pins"].items():
        assert re.search(rf"\|\s*{key}\s*\|\s*{name}\s*\|\s*AF{af}\s*\|", table), f"{b['name']}: {key} = {name} AF{af}"


def _variant(tmp_path: Path, base: str, **changes) -> Path:
    text = (BOARDS_DIR / f"{base}.toml").read_text()
    for key, value in changes.items():
        text, n = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        assert n == 1, key
    p = tmp_path / f"{base}.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "changes, message",
    [
        (
            {"hse_hz": "12000000"},
            "VCO input hse_hz/pll_m = 3 MHz outside 1-2 MHz",
        ),  # Discovery settings, 12 MHz crystal
        ({"hse_hz": "30000000", "pll_m": "15"}, "outside 4-26 MHz"),
        ({"pll_n": "220"}, "VCO output = 440 MHz outside 100-432 MHz"),
        ({"pll_n": "192"}, "SYSCLK = 192 MHz above 168 MHz"),
        ({"pll_p": "3"}, "pll_p = 3 must be 2, 4, 6 or 8"),
        ({"pll_q": "6"}, "48 MHz clock = 56 MHz above 48 MHz"),
        ({"apb1_div": "2"}, "APB1 = 84 MHz above 42 MHz"),
        ({"apb2_div": "1"}, "APB2 = 168 MHz above 84 MHz"),
        ({"vdd_mv": "2500"}, "vdd_mv = 2500 outside 2700-3600"),
        ({"servo_pwm": '"PA6"'}, "TIM2_CH1 is on PA5/PA15 only"),
        ({"link_tx": '"PA9"'}, "USART2_TX is on PA2/PD5 only"),
        ({"enc_pitch_a": '"PB4"'}, "TIM4_CH1 is on PB6/PD12 only"),
        ({"led": '"PB4"'}, "led = PB4 is already enc_plunge_a"),
        ({"usart": "4"}, "usart = 4: one of 1, 2, 3"),
        ({"replay_sector": "1"}, "must be 1, 2 and 3 in some order"),
        ({"key_sector": "10"}, "key_sector must be the last sector, 11"),
    ],
)
def test_a_board_outside_the_datasheet_is_refused_with_one_line_naming_it(tmp_path, changes, message):
    p = _variant(tmp_path, "f4-discovery", **changes)
    r = subprocess.run(
        [sys.executable, "-m", "aeroctl.boardcodegen", str(p), str(tmp_path / "out")], capture_output=True, text=True
    )
    assert r.returncode == 1
    assert message in r.stderr and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists(), "nothing written"


def test_a_port_the_package_lacks_is_refused(tmp_path):
    p = _variant(tmp_path, "feather-f405", led='"PD12"')  # LQFP64: no PD12
    with pytest.raises(boardcodegen.UserError, match="port D is not bonded out"):
        boardcodegen.read_board(p)


def test_a_hand_edited_profile_header_outside_the_limits_does_not_compile(tmp_path):
    boardcodegen.write_board_files(BOARDS_DIR / "f4-discovery.toml", tmp_path)
    h = tmp_path / "board_profile.h"
    h.write_text(h.read_text().replace("#define BOARD_PLL_N 168u", "#define BOARD_PLL_N 216u"))
    r = subprocess.run(
        [
            "arm-none-eabi-gcc",
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16",
            "-std=c11",
            "-fsyntax-only",
            f"-I{tmp_path}",
            "-Ifirmware/board/stm32f4",
            "-Ifirmware/board",
            "firmware/board/stm32f4/board_stm32f4.c",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "SYSCLK above 168 MHz" in r.stderr, r.stderr


def test_an_unknown_board_name_stops_make_with_one_line():
    r = subprocess.run(["make", "-n", "firmware", "BOARD=nosuch"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode != 0 and "BOARD=nosuch: no board file" in r.stderr
