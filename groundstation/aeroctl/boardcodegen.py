"""Render an STM32F4 board profile (firmware/board/stm32f4/boards/NAME.toml) for the firmware build.

Standard library only (the firmware build runs it). A board file names the hardware facts of one
board: crystal and PLL, the pins of the two encoders, the servo PWM, the link and the LED, the
supply voltage and the flash layout. Two outputs, both deterministic:

* ``board_profile.h``: ``BOARD_*`` macros that ``board_stm32f4.c`` compiles in (it re-checks the
  clock limits with ``static_assert``, so a hand-edited header is refused as well);
* ``board_memory.ld``: the linker script's MEMORY block and the sector symbols.

Every limit is checked here first, with a one-line error naming the key (exit 1):

* the clock tree against the STM32F405/407 datasheet (DS8626) and RM0090: HSE 4-26 MHz
  (1-50 MHz bypassed), PLLM 2-63 with a VCO input of 1-2 MHz, PLLN 50-432 with a VCO output of
  100-432 MHz, PLLP 2/4/6/8 with SYSCLK <= 168 MHz, PLLQ 2-15 with the 48 MHz clock <= 48 MHz,
  AHB <= 168, APB1 <= 42 and APB2 <= 84 MHz; the flash wait states follow from HCLK and VDD;
* VDD >= 2.7 V: the firmware programs flash 32 bits at a time and sets the brown-out reset to
  level 3 (about 2.8 V), which is only right for a 2.7-3.6 V supply;
* every pin against ST's alternate-function table for the signal it carries (STM32F405/407,
  from ST's pin data: TIM3_CH1 on PA6/PB4/PC6 with AF2, ...) and the package's ports; no pin twice;
* the flash layout against the sector map of the part (16 KiB sectors for the gain slots and the
  replay region, the key record in the last sector, code from sector 4).

Usage: ``python -m aeroctl.boardcodegen BOARD.toml OUT_DIR`` (writes both files).
"""

from __future__ import annotations

import hashlib
import re
import sys
import tomllib
from pathlib import Path

from .errors import UserError
from .fileio import read_text_file
from .rigcodegen import _write

MHZ = 1_000_000

# Signal -> {pin: alternate function} for the STM32F405/407 (ST's pin data, GPIO IP
# "STM32F417_gpio_v1_0"); only the signals this firmware drives.
AF_TABLE = {
    "TIM2_CH1": {"PA5": 1, "PA15": 1},
    "TIM3_CH1": {"PA6": 2, "PB4": 2, "PC6": 2},
    "TIM3_CH2": {"PA7": 2, "PB5": 2, "PC7": 2},
    "TIM4_CH1": {"PB6": 2, "PD12": 2},
    "TIM4_CH2": {"PB7": 2, "PD13": 2},
    "USART1_TX": {"PA9": 7, "PB6": 7},
    "USART1_RX": {"PA10": 7, "PB7": 7},
    "USART2_TX": {"PA2": 7, "PD5": 7},
    "USART2_RX": {"PA3": 7, "PD6": 7},
    "USART3_TX": {"PB10": 7, "PC10": 7, "PD8": 7},
    "USART3_RX": {"PB11": 7, "PC11": 7, "PD9": 7},
}
# Board-file key -> signal; the link's USART number is filled in.
PIN_SIGNALS = (
    ("enc_plunge_a", "TIM3_CH1"),
    ("enc_plunge_b", "TIM3_CH2"),
    ("enc_pitch_a", "TIM4_CH1"),
    ("enc_pitch_b", "TIM4_CH2"),
    ("servo_pwm", "TIM2_CH1"),
    ("link_tx", "USART{n}_TX"),
    ("link_rx", "USART{n}_RX"),
)
# Ports bonded out per package letter of the part number (STM32F40x "xRx" = LQFP64,
# "xVx" = LQFP100, "xZx" = LQFP144); LQFP64 has only PD2 of port D.
PACKAGE_PORTS = {"R": "ABC", "V": "ABCDE", "Z": "ABCDEFG"}
# Flash sectors of the STM32F405/407 by size (RM0090 table 5): 4 x 16 KiB, 1 x 64 KiB, then 128 KiB.
SECTOR_KIB_HEAD = (16, 16, 16, 16, 64)
# HCLK limit (MHz) per wait state for VDD 2.7-3.6 V (RM0090 table 10).
WAIT_STATE_MHZ_27V = (30, 60, 90, 120, 150, 168)
AHB_DIVS = {1: 0, 2: 8, 4: 9, 8: 10, 16: 11, 64: 12, 128: 13, 256: 14, 512: 15}
APB_DIVS = {1: 0, 2: 4, 4: 5, 8: 6, 16: 7}
USART_IRQ = {1: 37, 2: 38, 3: 39}


def _err(path: Path, msg: str) -> UserError:
    return UserError(f"board file {path}: {msg}")


def _int(path: Path, doc: dict, table: str, key: str) -> int:
    v = doc.get(table, {}).get(key)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _err(path, f"[{table}] {key} missing or not an integer")
    return v


def _str(path: Path, doc: dict, table: str, key: str) -> str:
    v = doc.get(table, {}).get(key)
    if not isinstance(v, str):
        raise _err(path, f"[{table}] {key} missing or not a string")
    return v


def sectors(size_kib: int) -> list[tuple[int, int]]:
    """(offset KiB, size KiB) of every sector of a 512 KiB or 1 MiB part.

    Parameters
    ----------
    size_kib : int
        Flash size [KiB] (512 or 1024).

    Returns
    -------
    list of (int, int)
        Four 16 KiB sectors, one of 64 KiB, then 128 KiB sectors to the end (RM0090).
    """
    out, off = [], 0
    while off < size_kib:
        kib = SECTOR_KIB_HEAD[len(out)] if len(out) < len(SECTOR_KIB_HEAD) else 128
        out.append((off, kib))
        off += kib
    return out


def parse_pin(path: Path, key: str, text: str, ports: str) -> tuple[int, int]:
    """A pin name like ``PA5`` as (port index, pin number), checked against the package.

    Parameters
    ----------
    path : Path
        The board file, for the errors.
    key : str
        The ``[pins]`` key being read, for the errors.
    text : str
        The pin name.
    ports : str
        The ports the package bonds out, e.g. ``"ABCDE"`` (``"ABC"`` also has PD2).

    Returns
    -------
    (int, int)
        Port (0 for A) and pin (0..15); a :class:`UserError` naming the key otherwise.
    """
    m = re.fullmatch(r"P([A-K])(\d{1,2})", text)
    if not m or int(m.group(2)) > 15:
        raise _err(path, f"[pins] {key} = {text!r} is not a pin name like PA5")
    port, pin = m.group(1), int(m.group(2))
    if port not in ports and not (port == "D" and pin == 2 and ports == "ABC"):
        raise _err(path, f"[pins] {key} = {text}: port {port} is not bonded out on this package")
    return ord(port) - ord("A"), pin


def check_clock(path: Path, doc: dict) -> dict:
    """Clock tree values, or a UserError naming the first limit broken.

    Checks the crystal (or bypass) frequency, the PLL's input, VCO and output ranges, the
    48 MHz USB clock limit, the bus dividers and bus limits (DS8626, RM0090), and that HCLK,
    the APB1 timer clock and the HSI fallback divide to whole MHz.

    Parameters
    ----------
    path : Path
        The board file, for the errors.
    doc : dict
        The parsed board file (its ``[clock]`` table is read).

    Returns
    -------
    dict
        The ``[clock]`` integers plus the derived ``bypass``, ``sysclk``, ``hclk``, ``apb1``,
        ``apb2``, ``apb1_tim``, ``hsi_m`` and ``vco_in``.
    """
    c = {
        k: _int(path, doc, "clock", k)
        for k in ("hse_hz", "pll_m", "pll_n", "pll_p", "pll_q", "ahb_div", "apb1_div", "apb2_div")
    }
    bypass = doc.get("clock", {}).get("hse_bypass", False)
    if not isinstance(bypass, bool):
        raise _err(path, "[clock] hse_bypass must be true or false")
    lo, hi = (1 * MHZ, 50 * MHZ) if bypass else (4 * MHZ, 26 * MHZ)
    if not lo <= c["hse_hz"] <= hi:
        raise _err(
            path,
            f"[clock] hse_hz = {c['hse_hz']} outside {lo // MHZ}-{hi // MHZ} MHz ({'bypass' if bypass else 'crystal'}, DS8626)",
        )
    if not 2 <= c["pll_m"] <= 63:
        raise _err(path, f"[clock] pll_m = {c['pll_m']} outside 2-63")
    vco_in = c["hse_hz"] / c["pll_m"]
    if not MHZ <= vco_in <= 2 * MHZ:
        raise _err(path, f"[clock] VCO input hse_hz/pll_m = {vco_in / MHZ:g} MHz outside 1-2 MHz (RM0090)")
    if not 50 <= c["pll_n"] <= 432:
        raise _err(path, f"[clock] pll_n = {c['pll_n']} outside 50-432")
    vco = vco_in * c["pll_n"]
    if not 100 * MHZ <= vco <= 432 * MHZ:
        raise _err(path, f"[clock] VCO output = {vco / MHZ:g} MHz outside 100-432 MHz (DS8626)")
    if c["pll_p"] not in (2, 4, 6, 8):
        raise _err(path, f"[clock] pll_p = {c['pll_p']} must be 2, 4, 6 or 8")
    sysclk = vco / c["pll_p"]
    if sysclk > 168 * MHZ:
        raise _err(path, f"[clock] SYSCLK = {sysclk / MHZ:g} MHz above 168 MHz (DS8626)")
    if not 2 <= c["pll_q"] <= 15:
        raise _err(path, f"[clock] pll_q = {c['pll_q']} outside 2-15")
    if vco / c["pll_q"] > 48 * MHZ:
        raise _err(path, f"[clock] 48 MHz clock = {vco / c['pll_q'] / MHZ:g} MHz above 48 MHz (DS8626)")
    if c["ahb_div"] not in AHB_DIVS:
        raise _err(path, f"[clock] ahb_div = {c['ahb_div']} not one of {sorted(AHB_DIVS)}")
    for k in ("apb1_div", "apb2_div"):
        if c[k] not in APB_DIVS:
            raise _err(path, f"[clock] {k} = {c[k]} not one of {sorted(APB_DIVS)}")
    hclk = sysclk / c["ahb_div"]
    apb1, apb2 = hclk / c["apb1_div"], hclk / c["apb2_div"]
    if apb1 > 42 * MHZ:
        raise _err(path, f"[clock] APB1 = {apb1 / MHZ:g} MHz above 42 MHz (DS8626)")
    if apb2 > 84 * MHZ:
        raise _err(path, f"[clock] APB2 = {apb2 / MHZ:g} MHz above 84 MHz (DS8626)")
    apb1_tim = apb1 * (1 if c["apb1_div"] == 1 else 2)
    for name, v in (("HCLK", hclk), ("APB1 timer clock", apb1_tim)):
        if v % MHZ:
            raise _err(path, f"[clock] {name} = {v / MHZ:g} MHz must be a whole number of MHz (µs clock, tick)")
    hsi_m = 16 * MHZ / vco_in
    if hsi_m != int(hsi_m) or not 2 <= hsi_m <= 63:
        raise _err(
            path,
            f"[clock] VCO input {vco_in / MHZ:g} MHz does not divide the 16 MHz HSI (the fallback when the crystal does not start)",
        )
    c.update(
        bypass=bypass,
        sysclk=int(sysclk),
        hclk=int(hclk),
        apb1=int(apb1),
        apb2=int(apb2),
        apb1_tim=int(apb1_tim),
        hsi_m=int(hsi_m),
        vco_in=int(vco_in),
    )
    return c


def read_board(path: str | Path) -> tuple[dict, str]:
    """(profile values, sha256 hex of the file) from a board file; UserError on any bad value.

    Parameters
    ----------
    path : str or Path
        The board file (``firmware/board/stm32f4/boards/NAME.toml``); its name must be the
        file's stem.

    Returns
    -------
    profile : dict
        Name, title, MCU, supply, clock tree (:func:`check_clock`), flash wait states, USART,
        pins, LED, flash layout and sectors.
    sha256 : str
        Hex digest of the file's bytes (written into the generated files).
    """
    p = Path(path)
    text = read_text_file(p, "board file")
    raw = text.encode("utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"board file {p}: not valid TOML: {exc}") from None
    name = _str(p, doc, "board", "name")
    if not re.fullmatch(r"[a-z0-9][a-z0-9-]{0,31}", name):
        raise _err(p, f"[board] name = {name!r}: lower-case letters, digits and '-', at most 32")
    if name != p.stem:
        raise _err(p, f"[board] name = {name!r} must be the file's name ({p.stem!r}: make firmware BOARD={p.stem})")
    title = _str(p, doc, "board", "title")
    mcu = _str(p, doc, "board", "mcu")
    m = re.fullmatch(r"STM32F40[57]([RVZ])([EG])", mcu)
    if not m:
        raise _err(p, f"[board] mcu = {mcu!r}: this firmware supports STM32F405/407 parts (e.g. STM32F405RG)")
    ports = PACKAGE_PORTS[m.group(1)]
    vdd = _int(p, doc, "board", "vdd_mv")
    if not 2700 <= vdd <= 3600:
        raise _err(
            p,
            f"[board] vdd_mv = {vdd} outside 2700-3600 (32-bit flash programming, 5 wait states at 168 MHz and brown-out level 3 need VDD >= 2.7 V)",
        )
    clk = check_clock(p, doc)
    ws = next((i for i, lim in enumerate(WAIT_STATE_MHZ_27V) if clk["hclk"] <= lim * MHZ), None)
    usart = _int(p, doc, "link", "usart")
    if usart not in USART_IRQ:
        raise _err(p, f"[link] usart = {usart}: one of 1, 2, 3")
    pins, used = {}, {}
    for key, sig in PIN_SIGNALS:
        sig = sig.format(n=usart)
        text = _str(p, doc, "pins", key)
        port, pin = parse_pin(p, key, text, ports)
        if text not in AF_TABLE[sig]:
            raise _err(
                p, f"[pins] {key} = {text}: {sig} is on {'/'.join(AF_TABLE[sig])} only (ST alternate-function table)"
            )
        if text in used:
            raise _err(p, f"[pins] {key} = {text} is already {used[text]}")
        used[text] = key
        pins[key] = (port, pin, AF_TABLE[sig][text], text)
    led = _str(p, doc, "pins", "led")
    led_pin = None
    if led:
        led_pin = parse_pin(p, "led", led, ports)
        if led in used:
            raise _err(p, f"[pins] led = {led} is already {used[led]}")
    fl = {
        k: _int(p, doc, "flash", k)
        for k in ("size_kib", "gain_slot_a_sector", "gain_slot_b_sector", "replay_sector", "code_sector", "key_sector")
    }
    if fl["size_kib"] != {"E": 512, "G": 1024}[m.group(2)]:
        raise _err(p, f"[flash] size_kib = {fl['size_kib']}: {mcu} has {({'E': 512, 'G': 1024})[m.group(2)]} KiB")
    secs = sectors(fl["size_kib"])
    small = [fl["gain_slot_a_sector"], fl["gain_slot_b_sector"], fl["replay_sector"]]
    if len(set(small)) != 3 or any(s not in (1, 2, 3) for s in small):
        raise _err(
            p,
            "[flash] gain_slot_a_sector, gain_slot_b_sector and replay_sector must be 1, 2 and 3 in some order (the 16 KiB sectors after the vector table)",
        )
    if fl["code_sector"] != 4:
        raise _err(p, "[flash] code_sector must be 4 (the first sector after the 16 KiB ones)")
    if fl["key_sector"] != len(secs) - 1:
        raise _err(p, f"[flash] key_sector must be the last sector, {len(secs) - 1}")
    return {
        "name": name,
        "title": title,
        "mcu": mcu,
        "vdd_mv": vdd,
        "clock": clk,
        "wait_states": ws,
        "usart": usart,
        "pins": pins,
        "led": led_pin,
        "led_name": led,
        "flash": fl,
        "sectors": secs,
    }, hashlib.sha256(raw).hexdigest()


def render_header(path: str | Path) -> str:
    """The text of ``board_profile.h``: the board's clock tree, pins, USART and flash layout as
    C macros.

    Parameters
    ----------
    path : str or Path
        The board file whose clock tree, pins and USART are rendered (:func:`read_board`).

    Returns
    -------
    str
        The header, with the board file's name and sha256 in its first comment.
    """
    b, sha = read_board(path)
    c = b["clock"]
    lines = [
        "/* Generated by aeroctl.boardcodegen from the board file; do not edit.",
        f" * board {Path(path).name}, sha256 {sha} */",
        "#ifndef AEROCTL_BOARD_PROFILE_H",
        "#define AEROCTL_BOARD_PROFILE_H",
        "",
        f'#define BOARD_PROFILE_NAME "{b["name"]}"',
        f'#define BOARD_PROFILE_SHA256 "{sha}"',
        f"#define BOARD_VDD_MV {b['vdd_mv']}u",
        "",
        "/* clock tree */",
        f"#define BOARD_HSE_HZ {c['hse_hz']}u",
        f"#define BOARD_HSE_BYPASS {1 if c['bypass'] else 0}",
        f"#define BOARD_PLL_M {c['pll_m']}u",
        f"#define BOARD_PLL_N {c['pll_n']}u",
        f"#define BOARD_PLL_P {c['pll_p']}u",
        f"#define BOARD_PLL_Q {c['pll_q']}u",
        f"#define BOARD_PLL_M_HSI {c['hsi_m']}u /* same VCO input from the 16 MHz HSI */",
        f"#define BOARD_AHB_DIV {c['ahb_div']}u",
        f"#define BOARD_APB1_DIV {c['apb1_div']}u",
        f"#define BOARD_APB2_DIV {c['apb2_div']}u",
        f"#define BOARD_HPRE_BITS {AHB_DIVS[c['ahb_div']]}u",
        f"#define BOARD_PPRE1_BITS {APB_DIVS[c['apb1_div']]}u",
        f"#define BOARD_PPRE2_BITS {APB_DIVS[c['apb2_div']]}u",
        f"#define BOARD_SYSCLK_HZ {c['sysclk']}u",
        f"#define BOARD_HCLK_HZ {c['hclk']}u",
        f"#define BOARD_APB1_HZ {c['apb1']}u",
        f"#define BOARD_APB2_HZ {c['apb2']}u",
        f"#define BOARD_APB1_TIMER_HZ {c['apb1_tim']}u",
        f"#define BOARD_FLASH_WAIT_STATES {b['wait_states']}u",
        "",
        "/* pins: port (0 = A), pin, alternate function */",
    ]
    for key, (port, pin, af, text) in b["pins"].items():
        k = key.upper()
        lines += [
            f"#define BOARD_PIN_{k}_PORT {port}u /* {text} */",
            f"#define BOARD_PIN_{k}_PIN {pin}u",
            f"#define BOARD_PIN_{k}_AF {af}u",
        ]
    if b["led"] is None:
        lines += ["#define BOARD_LED_PRESENT 0", "#define BOARD_LED_PORT 0u", "#define BOARD_LED_PIN 0u"]
    else:
        lines += [
            "#define BOARD_LED_PRESENT 1",
            f"#define BOARD_LED_PORT {b['led'][0]}u /* {b['led_name']} */",
            f"#define BOARD_LED_PIN {b['led'][1]}u",
        ]
    ports = {v[0] for v in b["pins"].values()} | ({b["led"][0]} if b["led"] else set())
    mask = sum(1 << x for x in ports)
    fl, secs = b["flash"], b["sectors"]
    lines += [
        f"#define BOARD_GPIO_PORT_MASK 0x{mask:02X}u /* RCC_AHB1ENR GPIOxEN bits */",
        "",
        "/* link */",
        f"#define BOARD_LINK_USART {b['usart']} /* baud: board_config_t.link_baud */",
        "",
        "/* flash layout (sector numbers and addresses) */",
        f"#define BOARD_FLASH_KIB {fl['size_kib']}u",
    ]
    for key in ("gain_slot_a", "gain_slot_b", "replay"):
        s = fl[f"{key}_sector"]
        lines += [
            f"#define BOARD_{key.upper()}_SECTOR {s}u",
            f"#define BOARD_{key.upper()}_ADDR 0x{0x08000000 + secs[s][0] * 1024:08X}u",
        ]
    lines += [f"#define BOARD_KEY_SECTOR {fl['key_sector']}u", "", "#endif", ""]
    return "\n".join(lines)


def render_memory(path: str | Path) -> str:
    """The text of ``board_memory.ld``: the linker's MEMORY regions and the gain, replay and key
    sector addresses of the board.

    Parameters
    ----------
    path : str or Path
        The board file whose flash layout is rendered.

    Returns
    -------
    str
        The linker script fragment.
    """
    b, sha = read_board(path)
    fl, secs = b["flash"], b["sectors"]
    addr = lambda s: 0x08000000 + secs[s][0] * 1024  # noqa: E731
    code_end = secs[fl["key_sector"]][0]
    return "\n".join(
        [
            f"/* Generated by aeroctl.boardcodegen from {Path(path).name} (sha256 {sha}); do not edit. */",
            "MEMORY",
            "{",
            "  FLASH_VEC (rx) : ORIGIN = 0x08000000, LENGTH = 16K",
            f"  FLASH     (rx) : ORIGIN = 0x{addr(fl['code_sector']):08X}, LENGTH = {code_end - secs[fl['code_sector']][0]}K",
            f"  KEYREC    (r)  : ORIGIN = 0x{addr(fl['key_sector']):08X}, LENGTH = {secs[fl['key_sector']][1]}K",
            "  RAM       (rwx): ORIGIN = 0x20000000, LENGTH = 128K",
            "}",
            f"_gain_slot_a = 0x{addr(fl['gain_slot_a_sector']):08X};",
            f"_gain_slot_b = 0x{addr(fl['gain_slot_b_sector']):08X};",
            f"_replay_region = 0x{addr(fl['replay_sector']):08X};",
            "",
        ]
    )


def write_board_files(board: str | Path, out_dir: str | Path) -> tuple[Path, Path]:
    """Write board_profile.h and board_memory.ld into out_dir.

    Parameters
    ----------
    board : str or Path
        The board file.
    out_dir : str or Path
        Folder for the two files (created; each file is replaced atomically).

    Returns
    -------
    (Path, Path)
        The header's and the linker fragment's paths.
    """
    h_text, ld_text = render_header(board), render_memory(board)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h, ld = out / "board_profile.h", out / "board_memory.ld"
    _write(h, h_text)
    _write(ld, ld_text)
    return h, ld


def main(argv: list[str] | None = None) -> int:
    """``python -m aeroctl.boardcodegen BOARD.toml OUT_DIR`` (the firmware build calls it).

    Parameters
    ----------
    argv : list of str or None
        ``BOARD.toml OUT_DIR`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when both files are written, 1 for a bad board file (one line on stderr), 2 on a
        usage error.
    """
    from .cliutil import tool_main

    return tool_main(
        argv, "python -m aeroctl.boardcodegen BOARD.toml OUT_DIR", (2,), write_board_files, "boardcodegen", error_exit=1
    )


if __name__ == "__main__":
    sys.exit(main())
