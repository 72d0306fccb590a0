"""The STM32F4 board layer (board_stm32f4.c, as compiled for each board profile) against modelled peripherals.

The images are build/stm32f4*/selftest.elf: the same board_stm32f4.o that is linked into that
board's firmware.elf, in an image that keeps every board.h function (the product image drops
the ones main.c does not call). tests/firmware/board/stm32f4/f4sim.py says what is modelled and how.
"""

from __future__ import annotations

import re
import struct
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from f4sim import SECTOR_16K, USART, F4Sim, Halted, PowerCut, WatchdogReset  # noqa: E402

from aeroctl import boardcodegen  # noqa: E402

pytestmark = pytest.mark.slow  # minutes of CPU: every test boots the board layer in an emulator

ROOT = Path(__file__).resolve().parents[4]
BOARDS_DIR = ROOT / "firmware/board/stm32f4/boards"
BOARDS = sorted(p.stem for p in BOARDS_DIR.glob("*.toml"))
MHZ = 1_000_000
ERR_ARG, ERR_NOT_ERASED = 1, 2
GPIO = 0x40020000
TIM2 = 2


def image(board: str, name: str = "selftest.elf") -> Path:
    out = ROOT / "build" / ("stm32f4" if board == "netduinoplus2" else f"stm32f4-{board}")
    elf = out / name
    assert elf.is_file(), f"{elf} missing: make test builds it"
    return elf


def profile(board: str) -> dict:
    return boardcodegen.read_board(BOARDS_DIR / f"{board}.toml")[0]


def boot(board: str, elf: str = "selftest.elf", **kw) -> F4Sim:
    p = profile(board)
    sim = F4Sim(image(board, elf), hse_hz=p["clock"]["hse_hz"], **kw)
    assert sim.board_init() == 0
    return sim


def signed(v: int) -> int:
    return v - (1 << 32) if v & 0x80000000 else v


def info(sim: F4Sim) -> dict:
    addr = sim.scratch(0x800, b"\0" * 24)
    sim.call("board_get_info", addr)
    emulated, gain_flash, core_hz, slot, flags, xtal, bor = struct.unpack("<??2xIII??2x", sim.read(addr, 20))
    return {
        "emulated": emulated,
        "gain_flash": gain_flash,
        "core_hz": core_hz,
        "reset_flags": flags,
        "crystal": xtal,
        "bor_level3": bor,
    }


def ticks(sim: F4Sim, n: int) -> list[int]:
    return [sim.call("board_wait_tick") for _ in range(n)]


# ---------------------------------------------------------------- clocks


@pytest.mark.parametrize("board", BOARDS)
def test_clock_tree_reaches_168_mhz_from_the_boards_crystal_with_wait_states_first(board):
    sim = boot(board)
    c = profile(board)["clock"]
    assert (sim.sysclk_hz(), sim.hclk_hz(), sim.apb_hz(1), sim.apb_hz(2)) == (168 * MHZ, 168 * MHZ, 42 * MHZ, 84 * MHZ)
    assert sim.periph[0x40023804] & (1 << 22), "PLL source is the crystal"
    assert 1 * MHZ <= sim.pll_vco_in_hz() <= 2 * MHZ
    assert sim.pll_vco_in_hz() == c["hse_hz"] / c["pll_m"]
    assert sim.flash_acr & 0xF == 5
    assert sim.periph[0x40023800] & (1 << 19), "clock security system on"
    i = info(sim)
    assert i["crystal"] and i["core_hz"] == 168 * MHZ and not i["emulated"] and i["gain_flash"]


def test_a_crystal_that_never_starts_gives_168_mhz_from_the_hsi_and_no_clock_security():
    sim = boot("feather-f405", hse_starts=False)
    assert sim.sysclk_hz() == 168 * MHZ
    assert not sim.periph[0x40023804] & (1 << 22)
    assert sim.pll_vco_in_hz() == 2 * MHZ
    assert not sim.periph[0x40023800] & ((1 << 19) | (1 << 16))
    assert not info(sim)["crystal"]


def test_the_same_image_on_a_board_with_another_crystal_would_run_the_pll_out_of_range():
    # Why board profiles: the Discovery image (8 MHz) on a 12 MHz board puts SYSCLK at 252 MHz.
    p = profile("f4-discovery")
    sim = F4Sim(image("f4-discovery"), hse_hz=12 * MHZ)
    assert sim.board_init() == 0
    assert sim.sysclk_hz() == 12 * MHZ * p["clock"]["pll_n"] // (p["clock"]["pll_m"] * 2) == 252 * MHZ


# ---------------------------------------------------------------- pins, link, PWM, encoders


@pytest.mark.parametrize("board", BOARDS)
def test_every_pin_gets_the_alternate_function_of_the_profile(board):
    sim = boot(board)
    p = profile(board)
    for key, (port, pin, af, _name) in p["pins"].items():
        base = GPIO + 0x400 * port
        assert (sim.periph.get(base, 0) >> (2 * pin)) & 3 == 2, f"{key} in AF mode"
        afr = sim.periph.get(base + (0x20 if pin < 8 else 0x24), 0)
        assert (afr >> (4 * (pin % 8))) & 0xF == af, f"{key} AF{af}"
        pull = (sim.periph.get(base + 0x0C, 0) >> (2 * pin)) & 3
        assert pull == (1 if key.startswith("enc") or key == "link_rx" else 0), key
    if p["led"]:
        port, pin = p["led"]
        assert (sim.periph.get(GPIO + 0x400 * port, 0) >> (2 * pin)) & 3 == 1
        assert sim.periph[GPIO + 0x400 * port + 0x18] == 1 << pin, "LED on after init"


DEFAULT_BAUD = int(re.search(r"\.link_baud = (\d+)u", (ROOT / "firmware/board/board.h").read_text()).group(1))


@pytest.mark.parametrize("board", BOARDS)
def test_link_runs_on_the_profiles_usart_at_the_default_baud_within_2_percent(board):
    sim = boot(board)
    n = profile(board)["usart"]
    assert abs(sim.uart_baud(n) - DEFAULT_BAUD) / DEFAULT_BAUD < 0.02
    assert sim.uarts[n].regs[0x0C] & 0x202C == 0x202C  # UE TE RE RXNEIE
    assert {37 + n - 1} <= sim.nvic_enabled
    others = [m for m in USART if m != n]
    assert all(sim.uarts[m].regs.get(0x0C, 0) == 0 for m in others)


def test_pwm_compare_follows_the_pulse_width_to_the_timer_tick_and_clamps_at_the_limits():
    sim = boot("f4-discovery")
    t = sim.tim[TIM2]
    assert t["arr_live"] + 1 == 84 * MHZ // 50 and t[0x34] == 126000  # 50 Hz frame, neutral 1.5 ms
    assert t[0x18] & 0x78 == 0x68 and t[0x20] & 1  # PWM mode 1, CCR1 preload, output on
    for ns in range(1_180_000, 1_820_001, 9_973):
        assert sim.call("board_write_servo_pulse_ns", ns) == 0
        assert t[0x34] == (ns * 84 + 500) // 1000, ns
    assert sim.call("board_write_servo_pulse_ns", 900_000) == 1 and t[0x34] == 1_180_000 * 84 // 1000
    assert sim.call("board_write_servo_pulse_ns", 2_500_000) == 1 and t[0x34] == 1_820_000 * 84 // 1000
    assert sim.call("board_write_servo_pulse_ns", 0) == 1 and t[0x34] == 1_180_000 * 84 // 1000


def test_encoder_counts_read_raw_and_wrap_at_16_bits_both_ways():
    sim = boot("feather-f405")
    buf = sim.scratch(0x400, b"\0" * 4)
    seen = []
    for _ in range(4):
        sim.move_encoder(3, 30_000)
        sim.move_encoder(4, -20_000)
        sim.call("board_read_encoder_counts", buf)
        seen.append(struct.unpack("<HH", sim.read(buf, 4)))
    assert seen == [(30000, 45536), (60000, 25536), (24464, 5536), (54464, 51072)]
    assert sim.tim[3][0x08] & 7 == 3 and sim.tim[4][0x2C] == 0xFFFF


# ---------------------------------------------------------------- link ring under interrupts


def test_link_rx_at_full_baud_under_interrupts_arrives_whole_and_in_order():
    sim = boot("f4-discovery")
    data = bytes((i * 37 + 11) & 0xFF for i in range(1500))
    sim.send_to_board(2, data)
    buf = sim.scratch(0x1000, b"\0" * 256)
    got = bytearray()
    for _ in range(40):
        sim.call("board_wait_tick")
        n = sim.call("board_read_link_bytes", buf, 256)
        got += sim.read(buf, n)
    assert bytes(got) == data
    assert sim.uarts[2].overruns == 0 and sim.call("board_get_link_rx_dropped") == 0
    assert sim.irq_count["usart"] >= len(data)


def test_link_rx_ring_full_counts_every_dropped_byte_and_keeps_the_first_ones():
    sim = boot("f4-discovery")
    data = bytes(range(256)) * 6  # 1536 bytes into a 1024-byte ring, nobody reading
    sim.send_to_board(2, data)
    ticks(sim, 20)
    assert sim.call("board_get_link_rx_dropped") == len(data) - 1024
    buf = sim.scratch(0x1000, b"\0" * 1100)
    n = sim.call("board_read_link_bytes", buf, 1100)
    assert sim.read(buf, n) == data[:1024]


def test_link_rx_ring_full_in_an_emulator_holds_the_bytes_in_the_usart_and_loses_none():
    # QEMU has no baud rate: its USART refills DR as fast as the ISR reads it, and a loop that
    # falls behind (QEMU translating new code) let a burst overflow the ring. In an emulator the
    # full ring stops the link's interrupt instead, and QEMU holds the rest (flow control).
    sim = F4Sim(image("netduinoplus2"), hse_hz=8 * MHZ, emulator=True)
    assert sim.board_init() == 0 and info(sim)["emulated"]
    data = bytes(range(256)) * 20  # 5120 bytes into a 1024-byte ring, nobody reading
    sim.send_to_board(1, data)
    ticks(sim, 5)
    assert 37 not in sim.nvic_enabled  # USART1's IRQ is off while the ring is full
    assert sim.call("board_get_link_rx_dropped") == 0 and sim.uarts[1].overruns == 0
    buf = sim.scratch(0x1000, b"\0" * 700)
    got = bytearray()
    for _ in range(40):
        n = sim.call("board_read_link_bytes", buf, 700)
        got += sim.read(buf, n)
        ticks(sim, 1)
    assert bytes(got) == data
    assert sim.call("board_get_link_rx_dropped") == 0 and sim.uarts[1].overruns == 0
    assert 37 in sim.nvic_enabled


def test_link_tx_leaves_whole_at_the_baud_rate_driven_by_the_tx_interrupt():
    sim = boot("feather-f405")
    data = bytes((7 * i) & 0xFF for i in range(2000))
    addr = sim.scratch(0x1000, data)
    queued = sim.call("board_write_link_bytes", addr, len(data))
    assert queued == 2000
    t0 = sim.cycles
    ticks(sim, 30)
    assert bytes(sim.uarts[3].tx_bytes) == data
    assert getattr(sim.uarts[3], "lost_tx", 0) == 0
    assert sim.seconds(sim.cycles - t0) >= 1999 * 10 / sim.uart_baud(3)


# ---------------------------------------------------------------- tick, time, overruns


def test_a_cpu_stall_is_counted_in_full_by_the_tick_count_missed_ticks_and_microseconds():
    sim = boot("f4-discovery", "firmware.elf")  # the product image: main.c reads the tick count
    # A stall before the loop's first tick (the watchdog is not running yet: during the loop
    # only the flash driver stalls this long, and it puts the watchdog on its long timeout).
    tick0, us0, sys0 = sim.call("board_get_tick_count"), sim.call64("board_get_time_us"), sim.irq_count["systick"]
    sim.advance(sim.cyc(1.66))  # the worst gain save measured (1.66 s), as a stall with no interrupt taken
    missed = sim.call("board_wait_tick")
    assert 1659 <= missed <= 1661
    assert sim.call("board_get_tick_count") - tick0 == missed
    assert abs(sim.call64("board_get_time_us") - us0 - 1_660_000) < 1000
    assert sim.irq_count["systick"] - sys0 <= 2, "SysTick alone would have counted it once"
    assert not sim.iwdg_running, "a step 1660 ticks late is not a healthy tick"
    assert ticks(sim, 3) == [0, 0, 0] and sim.iwdg_running


def test_a_flash_erase_shows_up_as_missed_ticks_after_it():
    sim = boot("feather-f405")
    ticks(sim, 3)
    assert sim.call("board_erase_gain_slot", 1) == 0
    missed = sim.call("board_wait_tick")
    assert missed >= 249, missed


def test_the_us_clock_extends_past_the_32_bit_wrap_of_tim5():
    sim = boot("f4-discovery")
    for _ in range(3):
        sim.advance(sim.cyc(1500.0))  # 25 min steps: read well within TIM5's 71.6 min wrap
        sim.call64("board_get_time_us")
    us = sim.call64("board_get_time_us")
    assert us > 1 << 32 and abs(us - 4_500_000_000) < 10_000


# ---------------------------------------------------------------- watchdog


def test_watchdog_starts_with_the_first_healthy_tick_and_times_out_in_51_to_141_ms():
    sim = boot("f4-discovery")
    assert not sim.iwdg_running
    ticks(sim, 1)
    assert sim.iwdg_running and sim.dbg[0x08] & (1 << 12)
    for lsi, lo, hi in ((47000, 0.050, 0.060), (17000, 0.130, 0.142)):
        sim.lsi_hz = lsi
        assert lo <= sim.iwdg_timeout_s() <= hi


def test_watchdog_fed_by_a_loop_on_time_never_fires():
    sim = boot("f4-discovery", lsi_hz=47000)  # the fastest LSI: the shortest timeout
    feeds0 = sim.iwdg_feeds
    ticks(sim, 300)  # 0.3 s, several timeouts long
    assert sim.iwdg_feeds - feeds0 >= 300


def test_a_hung_loop_is_reset_by_the_watchdog_and_nothing_else_feeds_it():
    sim = boot("f4-discovery", lsi_hz=17000)  # the slowest LSI: the longest timeout
    ticks(sim, 5)
    feeds = sim.iwdg_feeds
    buf = sim.scratch(0x400, b"\0" * 4)
    with pytest.raises(WatchdogReset):
        for _ in range(20):  # everything a stuck step might still call, but no board_wait_tick
            sim.advance(sim.cyc(0.01))
            sim.call("board_read_encoder_counts", buf)
            sim.call("board_write_servo_pulse_ns", 1_600_000)
            sim.call("board_read_link_bytes", buf, 4)
            sim.call64("board_get_time_us")
    assert sim.iwdg_feeds == feeds
    assert 0.130 <= sim.seconds(sim._iwdg_expiry() - sim.iwdg_reload_at) <= 0.142
    assert sim.cycles - sim._iwdg_expiry() <= sim.cyc(0.0105), "reset at the first instruction after the timeout"


def test_ticks_late_by_more_than_5_do_not_feed_the_watchdog():
    sim = boot("feather-f405")
    ticks(sim, 3)
    f = sim.iwdg_feeds
    sim.advance(sim.cyc(0.0045))  # 4-5 ticks late: still healthy
    assert sim.call("board_wait_tick") in (4, 5) and sim.iwdg_feeds == f + 1
    sim.advance(sim.cyc(0.010))  # 10 ticks late: not fed
    assert sim.call("board_wait_tick") >= 10 and sim.iwdg_feeds == f + 1
    with pytest.raises(WatchdogReset):
        for _ in range(20):
            sim.advance(sim.cyc(0.010))
            sim.call("board_wait_tick")


def test_a_disarmed_flash_erase_longer_than_the_flying_timeout_does_not_reset():
    sim = boot("f4-discovery", lsi_hz=47000)
    ticks(sim, 3)
    fly = sim.iwdg_timeout_s()
    assert sim.call("board_erase_gain_slot", 0) == 0  # 250 ms stall > 50 ms flying timeout
    assert sim.iwdg_timeout_s() == pytest.approx(fly), "back to the flying timeout after the erase"
    ticks(sim, 3)


def test_fatal_holds_neutral_then_the_watchdog_resets_the_mcu():
    sim = boot("feather-f405")
    ticks(sim, 2)
    sim.call("board_write_servo_pulse_ns", 1_700_000)
    msg = sim.scratch(0x500, b"test\0")
    with pytest.raises(WatchdogReset):
        sim.call("board_fatal", msg)
    assert sim.tim[TIM2][0x34] == 126000, "neutral compare until the reset"
    assert b"FATAL test" in bytes(sim.uarts[3].tx_bytes)


def test_fatal_before_the_loop_started_parks_at_neutral_without_a_watchdog():
    sim = boot("feather-f405")
    msg = sim.scratch(0x500, b"init\0")
    with pytest.raises((Halted, RuntimeError)):
        sim.call("board_fatal", msg, max_insns=5_000_000)
    assert not sim.iwdg_running and sim.tim[TIM2][0x34] == 126000


def test_a_stopped_crystal_stops_the_servo_pulses_and_the_watchdog_resets():
    sim = boot("f4-discovery")
    ticks(sim, 2)
    sim.periph[0x4002380C] = 1 << 7  # CSSF
    with pytest.raises(WatchdogReset):
        sim.call("NMI_Handler")
    assert sim.tim[TIM2][0x20] & 1 == 0, "no pulses at a wrong clock"


def test_reset_cause_is_reported_then_cleared():
    sim = boot("f4-discovery", reset_flags=1 << 29)
    assert info(sim)["reset_flags"] == 1 << 29
    assert sim.periph[0x40023874] & (0xFE << 24) == 0


def test_brown_out_level_3_is_written_once_and_kept():
    sim = boot("feather-f405", bor_bits=3)  # factory: BOR off
    assert (sim.optcr >> 2) & 3 == 0 and getattr(sim, "opt_programs", 0) == 1 and sim.optcr & 1
    assert info(sim)["bor_level3"]
    again = boot("feather-f405", bor_bits=0)
    assert getattr(again, "opt_programs", 0) == 0 and info(again)["bor_level3"]


# ---------------------------------------------------------------- flash driver


def test_erase_program_verify_runs_the_unlock_sequence_and_locks_again():
    sim = boot("f4-discovery")
    sim.flash_log.clear()
    assert sim.call("board_erase_gain_slot", 1) == 0
    assert sim.flash_log[:2] == ["KEYR", "KEYR"]
    assert "CR=0x00000212" in sim.flash_log and "CR=0x80000000" in sim.flash_log  # SER SNB=2 x32; LOCK
    assert sim.flash_locked and sim.cells[SECTOR_16K : 2 * SECTOR_16K] == b"\xff" * SECTOR_16K
    data = bytes(range(64))
    assert sim.call("board_write_gain_slot", 1, 16, sim.scratch(0x600, data), 64) == 0
    assert sim.cells[SECTOR_16K + 16 : SECTOR_16K + 80] == data
    assert sum(1 for x in sim.flash_log if x.startswith("program 4B")) == 16, "word programming"
    assert sim.flash_locked
    before = bytes(sim.cells)
    assert signed(sim.call("board_write_gain_slot", 1, 16, sim.scratch(0x600, data), 4)) == -ERR_NOT_ERASED
    assert signed(sim.call("board_write_gain_slot", 1, SECTOR_16K - 2, sim.scratch(0x600, data), 4)) == -ERR_ARG
    assert bytes(sim.cells) == before


def _save(sim: F4Sim, slot: int, data: bytes) -> None:
    assert sim.call("board_erase_gain_slot", slot) == 0
    assert sim.call("board_write_gain_slot", slot, 0, sim.scratch(0x600, data), len(data)) == 0


def test_a_power_cut_at_every_flash_step_leaves_the_other_slot_and_the_replay_region_intact():
    board = "feather-f405"
    old = bytes((3 * i + 1) & 0xFF for i in range(32))
    new = bytes((5 * i + 2) & 0xFF for i in range(32))
    cells = bytearray(b"\xff" * 3 * SECTOR_16K)
    cells[0:32] = old  # slot A holds the last good record
    cells[SECTOR_16K : SECTOR_16K + 32] = old  # slot B the one before
    cells[2 * SECTOR_16K : 2 * SECTOR_16K + 16] = b"R" * 16  # a replay record
    ref = boot(board, flash_cells=bytes(cells))
    ref.flash_steps = 0
    _save(ref, 1, new)
    steps = ref.flash_steps
    assert steps > 10
    for k in range(1, steps + 1):
        sim = boot(board, flash_cells=bytes(cells), seed=k)
        sim.flash_steps, sim.power_cut_at = 0, k
        with pytest.raises(PowerCut):
            _save(sim, 1, new)
        torn = bytes(sim.cells)
        assert torn[0:SECTOR_16K] == bytes(cells[0:SECTOR_16K]), f"cut at step {k} touched slot A"
        assert torn[2 * SECTOR_16K :] == bytes(cells[2 * SECTOR_16K :]), f"cut at step {k} touched the replay region"
        again = boot(board, flash_cells=torn)  # power back: the controller is locked, the save is redone
        assert again.flash_locked
        _save(again, 1, new)
        assert bytes(again.cells[SECTOR_16K : SECTOR_16K + 32]) == new and bytes(again.cells[0:32]) == old
