"""Run the STM32F4 board layer's ARM code against models of its peripherals (the unicorn CPU emulator).

Why unicorn and not a host build against modelled register blocks: the code under test is the
very object code of ``build/stm32f4*/firmware.elf`` (compiled by arm-none-eabi-gcc -O2 as shipped,
with its inline ``cpsid``/``wfi``/``primask`` assembly), and every peripheral access is a real
load or store that a model answers. A host build would need every register turned into a
function call and the interrupt masking faked, and would test other code than the one that flies.

What is modelled (register behaviour from RM0090, only what the board layer uses):

* RCC: HSI ready at reset; HSE ready some time after HSEON (or never: ``hse_starts=False``); PLL
  lock; SYSCLK switch; the clock tree's frequencies are computed from PLLCFGR/CFGR as the
  hardware would, so a test sees what the firmware really configured; CSR reset flags.
* FLASH: ACR wait states; the KEYR unlock sequence (a wrong key locks until reset); CR LOCK, SER,
  SNB, PG, PSIZE, STRT; BSY during an erase or program with the CPU stalled meanwhile (time
  advances by the datasheet's typical duration, no instruction runs, no interrupt is taken);
  programming only clears bits; PGSERR/PGPERR for a write outside PG mode or of the wrong width;
  option bytes (BOR level) through OPTKEYR/OPTCR. Sectors 1-3 are the modelled cells; a
  ``power_cut_at`` step number stops everything at that flash step (mid-erase leaves the sector
  part erased, mid-program leaves the word unwritten).
* TIM2 (PWM registers), TIM3/TIM4 (encoder mode: ``move_encoder`` turns the shaft), TIM5 (the µs
  time base: counts at the APB1 timer clock / (PSC+1)).
* USART1/2/3: BRR gives the byte time; bytes queued with ``send_to_board`` arrive at their time
  (RXNE, overrun when the previous byte was not read); DR writes leave at the byte time (TXE).
* ``emulator=True`` models QEMU instead of silicon where the board tells them apart: HSIRDY stays
  clear (the board's emulator test), the core runs at 168 MHz with no clock tree, and a USART
  has no baud rate (a byte every ``EMU_BYTE_CYCLES``) and holds the next byte while RXNE is set
  instead of overrunning (QEMU's USART accepts nothing while DR is full).
* SysTick, NVIC enable (ISER) and disable (ICER) bits, PRIMASK: interrupts are taken between instructions when enabled and
  not masked, by running the handler on the interrupted context's stack and restoring it.
* IWDG: PR/RLR behind the 0x5555 key with PVU/RVU busy for a few LSI cycles, 0xCCCC starts,
  0xAAAA reloads; the counter runs at ``lsi_hz`` / prescaler and at zero resets the MCU (the run
  stops with WatchdogReset).

Time is one core cycle per instruction plus modelled stalls (instructions, not cycles: the
figures are lower bounds of real time, which is what the overrun tests need).
"""

from __future__ import annotations

import random
import struct
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from unicorn import UC_ARCH_ARM, UC_HOOK_CODE, UC_MODE_MCLASS, UC_MODE_THUMB, Uc, UcError
from unicorn import arm_const as A

FLASH_BASE = 0x08000000
FLASH_BYTES = 1 << 20
CELLS_BASE = 0x08004000  # sectors 1-3: the gain slots and the replay region (modelled cells)
CELLS_BYTES = 0xC000
RAM_BASE = 0x20000000
RAM_BYTES = 128 * 1024
SCRATCH = 0x30000000  # argument structs and the return stub
SCRATCH_BYTES = 0x10000
RET_STUB = SCRATCH  # "b ." : a call returns here
IRQ_STUB = SCRATCH + 4
PERIPH_BASE = 0x40000000
PERIPH_BYTES = 0x80000
SCS_BASE = 0xE000E000
DBG_BASE = 0xE0042000
HSI_HZ = 16_000_000
EMU_HZ = 168_000_000
EMU_BYTE_CYCLES = 40  # QEMU's chardev feeds a byte as soon as the USART takes it: far faster than any baud

RCC = 0x40023800
FLASH_R = 0x40023C00
IWDG = 0x40003000
TIM = {2: 0x40000000, 3: 0x40000400, 4: 0x40000800, 5: 0x40000C00}
USART = {1: 0x40011000, 2: 0x40004400, 3: 0x40004800}
USART_IRQ = {1: 37, 2: 38, 3: 39}
GPIO_BASE = 0x40020000

SECTOR_16K = 0x4000
ERASE_16K_S = 0.25  # typical 16 KiB sector erase at x32 (DS8626)
PROGRAM_S = 16e-6  # typical word/byte program time


class PowerCut(Exception):
    """The model cut the power at the requested flash step."""


class WatchdogReset(Exception):
    """The IWDG counter reached zero: the MCU resets."""


class Halted(Exception):
    """The firmware parked itself (board_exit/board_fatal: a WFI loop with interrupts masked)."""


def elf_symbols(elf: Path) -> dict[str, int]:
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], check=True, capture_output=True, text=True).stdout
    syms = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3:
            syms[parts[2]] = int(parts[0], 16)
    return syms


def elf_segments(elf: Path) -> list[tuple[int, bytes, int]]:
    """(address, file bytes, memory size) of each PT_LOAD segment, at its run address."""
    data = elf.read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 1:
        raise ValueError(f"{elf}: not a 32-bit ELF")
    (e_phoff,) = struct.unpack_from("<I", data, 28)
    e_phentsize, e_phnum = struct.unpack_from("<HH", data, 42)
    segs = []
    for i in range(e_phnum):
        p_type, p_offset, p_vaddr, p_paddr, p_filesz, p_memsz = struct.unpack_from(
            "<6I", data, e_phoff + i * e_phentsize
        )
        if p_type == 1 and p_memsz:
            segs.append((p_vaddr, data[p_offset : p_offset + p_filesz], p_memsz, p_paddr))
    return segs


@dataclass
class Uart:
    n: int
    regs: dict = field(default_factory=lambda: {0x00: 0xC0, 0x08: 0, 0x0C: 0})
    rx_queue: list = field(default_factory=list)  # (cycle, byte)
    rx_data: int = 0
    tx_busy_until: int = 0
    tx_bytes: bytearray = field(default_factory=bytearray)
    overruns: int = 0


class F4Sim:
    """One STM32F4 with the given firmware image, powered on (or reset) with `flash_cells`."""

    def __init__(
        self,
        elf: Path,
        *,
        hse_hz: int,
        hse_starts: bool = True,
        lsi_hz: float = 32000.0,
        flash_cells: bytes | None = None,
        reset_flags: int = 0x0C000000,
        bor_bits: int = 3,
        power_cut_at: int | None = None,
        seed: int = 1,
        emulator: bool = False,
    ):
        self.elf = Path(elf)
        self.emulator = emulator
        self.sym = elf_symbols(self.elf)
        self.hse_hz, self.hse_starts, self.lsi_hz = hse_hz, hse_starts, lsi_hz
        self.rng = random.Random(seed)
        self.cycles = 0
        self.stall_cycles = 0
        self.uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        self.uc.ctl_set_cpu_model(A.UC_CPU_ARM_CORTEX_M4)
        uc = self.uc
        uc.mem_map(FLASH_BASE, CELLS_BASE - FLASH_BASE)
        uc.mmio_map(CELLS_BASE, CELLS_BYTES, self._cell_read, None, self._cell_write, None)
        uc.mem_map(CELLS_BASE + CELLS_BYTES, FLASH_BYTES - (CELLS_BASE + CELLS_BYTES - FLASH_BASE))
        uc.mem_map(RAM_BASE, RAM_BYTES)
        uc.mem_map(SCRATCH, SCRATCH_BYTES)
        uc.mem_write(RET_STUB, b"\xfe\xe7\xfe\xe7")  # b . ; b .
        uc.mmio_map(PERIPH_BASE, PERIPH_BYTES, self._p_read, None, self._p_write, None)
        uc.mmio_map(SCS_BASE, 0x1000, self._scs_read, None, self._scs_write, None)
        uc.mmio_map(DBG_BASE, 0x1000, self._dbg_read, None, self._dbg_write, None)
        self.cells = bytearray(flash_cells if flash_cells is not None else b"\xff" * CELLS_BYTES)
        for addr, blob, memsz, paddr in elf_segments(self.elf):
            if CELLS_BASE <= addr < CELLS_BASE + CELLS_BYTES:
                raise ValueError("image loads into the gain/replay sectors")
            uc.mem_write(addr, blob + b"\0" * (memsz - len(blob)))
        # peripheral state
        self.periph: dict[int, int] = {}
        self.periph[RCC + 0x00] = 0x81 if emulator else 0x83  # HSION | HSIRDY (not in QEMU), HSITRIM
        self.periph[RCC + 0x04] = 0x24003010
        self.periph[RCC + 0x74] = reset_flags | 0x0E000000 * 0  # CSR
        self.hse_ready_at = None
        self.pll_ready_at = None
        self.sws = 0
        self._cut = False
        self._pending_exc = None
        self._irq_now = False
        self.syst_next = 0
        self._check_at = 0
        self._last_masked_wfi = None
        self.flash_locked = True
        self.flash_key_state = 0
        self.flash_hard_locked = False
        self.opt_locked = True
        self.opt_key_state = 0
        self.optcr = 0x0FFFAAE0 | (bor_bits << 2) | 1  # factory default 0x0FFFAAED: BOR off, locked
        self.flash_busy_until = 0
        self.flash_sr = 0
        self.flash_cr = 0x80000000
        self.flash_acr = 0
        self.flash_steps = 0
        self.power_cut_at = power_cut_at
        self.flash_log: list[str] = []
        self.erase_count = 0
        self.program_count = 0
        self.tim: dict[int, dict[int, int]] = {n: {} for n in TIM}
        self.tim5_origin = (0, 0)  # (cycle, count) at the last CEN/CNT write
        self.uarts = {n: Uart(n) for n in USART}
        # SCS
        self.syst_csr = 0
        self.syst_rvr = 0
        self.syst_origin = 0  # cycle at which the current count-down started
        self.syst_pending = False
        self.nvic_enabled: set[int] = set()
        self.scs: dict[int, int] = {}
        self.dbg: dict[int, int] = {}
        # IWDG
        self.iwdg_running = False
        self.iwdg_unlocked = False
        self.iwdg_pr = 0
        self.iwdg_rlr = 0xFFF
        self.iwdg_reload_at = 0  # cycle of the last reload
        self.iwdg_busy_until = 0
        self.iwdg_feeds = 0
        self.in_irq = False
        self.irq_count = {"systick": 0, "usart": 0}
        uc.hook_add(UC_HOOK_CODE, self._on_insn)
        self.sp_top = self.sym["_estack"]

    # ------------------------------------------------------------------ clock tree (as configured)
    def sysclk_hz(self) -> int:
        if self.emulator:
            return EMU_HZ
        sws = self.sws
        if sws == 2:
            return self.pll_out_hz()
        if sws == 1:
            return self.hse_hz
        return HSI_HZ

    def pll_out_hz(self) -> int:
        pll = self.periph.get(RCC + 0x04, 0)
        m, n, p = pll & 0x3F, (pll >> 6) & 0x1FF, ((pll >> 16) & 3) * 2 + 2
        src = self.hse_hz if pll & (1 << 22) else HSI_HZ
        return src * n // (m * p) if m else 0

    def pll_vco_in_hz(self) -> float:
        pll = self.periph.get(RCC + 0x04, 0)
        src = self.hse_hz if pll & (1 << 22) else HSI_HZ
        return src / (pll & 0x3F)

    def _div(self, bits: int, table: dict[int, int]) -> int:
        return table.get(bits, 1)

    def hclk_hz(self) -> int:
        hpre = (self.periph.get(RCC + 0x08, 0) >> 4) & 0xF
        return self.sysclk_hz() // ({8: 2, 9: 4, 10: 8, 11: 16, 12: 64, 13: 128, 14: 256, 15: 512}.get(hpre, 1))

    def apb_hz(self, n: int) -> int:
        if self.emulator:
            return EMU_HZ // (4 if n == 1 else 2)
        bits = (self.periph.get(RCC + 0x08, 0) >> (10 if n == 1 else 13)) & 7
        return self.hclk_hz() // {4: 2, 5: 4, 6: 8, 7: 16}.get(bits, 1)

    def apb1_timer_hz(self) -> int:
        bits = (self.periph.get(RCC + 0x08, 0) >> 10) & 7
        return self.apb_hz(1) * (2 if bits >= 4 else 1)

    def seconds(self, cycles: int | None = None) -> float:
        return (self.cycles if cycles is None else cycles) / self.hclk_hz()

    def cyc(self, seconds: float) -> int:
        return int(seconds * self.hclk_hz())

    def advance(self, cycles: int) -> None:
        """Time passes with the CPU stalled (no instruction, no interrupt)."""
        self.cycles += cycles
        self.stall_cycles += cycles
        self._check_at = 0

    # ------------------------------------------------------------------ flash cells
    def _cell_read(self, uc, offset, size, _ud):
        return int.from_bytes(self.cells[offset : offset + size], "little")

    def _cell_write(self, uc, offset, size, value, _ud):
        if self._flash_step(f"program {size}B @0x{CELLS_BASE + offset:08X}"):
            if self.flash_cr & 1 and not self.flash_locked:
                # cut mid-program: some of the bits that were to be cleared are
                mask = self.rng.getrandbits(8 * size)
                data = (value | mask).to_bytes(size, "little")
                old = self.cells[offset : offset + size]
                self.cells[offset : offset + size] = bytes(a & b for a, b in zip(old, data))
            return
        cr = self.flash_cr
        psize = {0: 1, 1: 2, 2: 4, 3: 8}[(cr >> 8) & 3]
        if self.flash_locked or not (cr & 1):
            self.flash_sr |= 1 << 7  # PGSERR: a write outside programming mode
            return
        if size != psize:
            self.flash_sr |= 1 << 6  # PGPERR: parallelism mismatch
            return
        data = value.to_bytes(size, "little")
        old = self.cells[offset : offset + size]
        self.cells[offset : offset + size] = bytes(a & b for a, b in zip(old, data))
        self.program_count += 1
        self.advance(self.cyc(PROGRAM_S))

    def _flash_step(self, what: str) -> bool:
        """Count one flash step; True when the power is (now) off, so the step has no effect."""
        if self._cut:
            return True
        self.flash_steps += 1
        self.flash_log.append(what)
        if self.power_cut_at is not None and self.flash_steps >= self.power_cut_at:
            self.uc.emu_stop()
            self._cut = True
            self._pending_exc = PowerCut(f"power cut at flash step {self.flash_steps}: {what}")
            return True
        return False

    # ------------------------------------------------------------------ peripherals
    def _p_read(self, uc, offset, size, _ud):
        self._check_at = 0
        addr = PERIPH_BASE + offset
        v = self._p_read32(addr & ~3)
        return (v >> (8 * (addr & 3))) & ((1 << (8 * size)) - 1)

    def _p_read32(self, addr: int) -> int:
        now = self.cycles
        if addr == RCC + 0x00:
            cr = self.periph.get(addr, 0)
            if self.hse_ready_at is not None and now >= self.hse_ready_at:
                cr |= 1 << 17
            if self.pll_ready_at is not None and now >= self.pll_ready_at:
                cr |= 1 << 25
            return cr
        if addr == RCC + 0x08:
            return (self.periph.get(addr, 0) & ~0xC) | (self.sws << 2)
        if addr == RCC + 0x74:
            csr = self.periph.get(addr, 0)
            if csr & 1:
                csr |= 2  # LSIRDY
            return csr
        if addr == FLASH_R + 0x00:
            return self.flash_acr
        if addr == FLASH_R + 0x0C:
            sr = self.flash_sr
            if now < self.flash_busy_until:
                sr |= 1 << 16
            return sr
        if addr == FLASH_R + 0x10:
            return self.flash_cr | (0x80000000 if self.flash_locked else 0)
        if addr == FLASH_R + 0x14:
            return self.optcr
        if addr == IWDG + 0x0C:
            return 3 if now < self.iwdg_busy_until else 0
        for n, base in TIM.items():
            if base <= addr < base + 0x400:
                return self._tim_read(n, addr - base)
        for n, base in USART.items():
            if base <= addr < base + 0x400:
                return self._uart_read(self.uarts[n], addr - base)
        return self.periph.get(addr, 0)

    def _hse_ready(self) -> bool:
        return self.hse_ready_at is not None and self.cycles >= self.hse_ready_at

    def _pll_ready(self) -> bool:
        return self.pll_ready_at is not None and self.cycles >= self.pll_ready_at

    def _p_write(self, uc, offset, size, value, _ud):
        self._check_at = 0
        if self._cut:
            return
        addr = PERIPH_BASE + offset
        if size != 4:
            old = self._p_read32(addr & ~3)
            sh = 8 * (addr & 3)
            mask = ((1 << (8 * size)) - 1) << sh
            value = (old & ~mask) | ((value << sh) & mask)
            addr &= ~3
        self._p_write32(addr, value & 0xFFFFFFFF)

    def _p_write32(self, addr: int, v: int) -> None:
        now = self.cycles
        if addr == RCC + 0x00:
            self.periph[addr] = v & ~((1 << 17) | (1 << 25) | 2) | 2
            if v & (1 << 16) and self.hse_starts and self.hse_ready_at is None:
                self.hse_ready_at = now + 2000
            if not v & (1 << 16):
                self.hse_ready_at = None
            if v & (1 << 24) and self.pll_ready_at is None:
                self.pll_ready_at = now + 3000
            return
        if addr == RCC + 0x08:
            sw = v & 3
            if (sw == 0) or (sw == 1 and self._hse_ready()) or (sw == 2 and self._pll_ready()):
                self.sws = sw
            self.periph[addr] = v
            return
        if addr == RCC + 0x74:
            if v & (1 << 24):  # RMVF
                v &= ~(0xFE << 24)
                v &= ~(1 << 24)
            self.periph[addr] = v
            return
        if addr == FLASH_R + 0x00:
            self.flash_acr = v & 0x1F0F  # DCRST/ICRST self-clear in effect
            return
        if addr == FLASH_R + 0x04:  # KEYR
            if self._flash_step("KEYR"):
                return
            if self.flash_hard_locked:
                return
            if self.flash_key_state == 0 and v == 0x45670123:
                self.flash_key_state = 1
            elif self.flash_key_state == 1 and v == 0xCDEF89AB:
                self.flash_locked = False
                self.flash_key_state = 0
            else:
                self.flash_hard_locked = True  # a wrong sequence locks until reset (RM0090 3.6.1)
            return
        if addr == FLASH_R + 0x08:  # OPTKEYR
            if self.opt_key_state == 0 and v == 0x08192A3B:
                self.opt_key_state = 1
            elif self.opt_key_state == 1 and v == 0x4C5D6E7F:
                self.opt_locked = False
                self.optcr &= ~1
                self.opt_key_state = 0
            return
        if addr == FLASH_R + 0x0C:
            self.flash_sr &= ~(v & 0xF3)  # write 1 to clear
            return
        if addr == FLASH_R + 0x10:
            cut = self._flash_step(f"CR=0x{v:08X}")
            if self.flash_locked:
                return
            if cut:
                if v & (1 << 16) and v & 2 and 1 <= (v >> 3) & 0xF <= 3:
                    off = (((v >> 3) & 0xF) - 1) * SECTOR_16K  # cut mid-erase: part of the sector erased
                    k = self.rng.randrange(SECTOR_16K)
                    self.cells[off : off + k] = b"\xff" * k
                return
            if v & 0x80000000:
                self.flash_locked = True
                self.flash_cr = v & 0x7FFFFFFF
                return
            self.flash_cr = v
            if v & (1 << 16) and v & 2:  # STRT with SER
                snb = (v >> 3) & 0xF
                if 1 <= snb <= 3:
                    self._erase(snb)
                self.flash_cr &= ~(1 << 16)
            return
        if addr == FLASH_R + 0x14:
            if self.opt_locked:
                return
            if v & 2:  # OPTSTRT
                self.optcr = v & ~2
                self.advance(self.cyc(0.016))  # option byte programming: the CPU stalls on flash
                self.opt_programs = getattr(self, "opt_programs", 0) + 1
            else:
                self.optcr = v
            if v & 1:
                self.opt_locked = True
            return
        if addr == IWDG + 0x00:
            self._iwdg_key(v & 0xFFFF)
            return
        if addr in (IWDG + 0x04, IWDG + 0x08):
            if self.iwdg_unlocked:
                if addr == IWDG + 0x04:
                    self.iwdg_pr = v & 7
                else:
                    self.iwdg_rlr = v & 0xFFF
                self.iwdg_busy_until = now + int(5 * self.hclk_hz() / self.lsi_hz)
            return
        for n, base in TIM.items():
            if base <= addr < base + 0x400:
                self._tim_write(n, addr - base, v)
                return
        for n, base in USART.items():
            if base <= addr < base + 0x400:
                self._uart_write(self.uarts[n], addr - base, v)
                return
        self.periph[addr] = v

    def _erase(self, sector: int) -> None:
        off = (sector - 1) * SECTOR_16K
        self.erase_count += 1
        self.cells[off : off + SECTOR_16K] = b"\xff" * SECTOR_16K
        self.flash_sr |= 1  # EOP
        self.advance(self.cyc(ERASE_16K_S))

    # ------------------------------------------------------------------ IWDG
    def _iwdg_key(self, key: int) -> None:
        if key == 0x5555:
            self.iwdg_unlocked = True
        elif key == 0xAAAA:
            self.iwdg_unlocked = False
            self.iwdg_reload_at = self.cycles
            self.iwdg_feeds += 1
            self._iwdg_rlr_live = self.iwdg_rlr
            self._iwdg_pr_live = self.iwdg_pr
        elif key == 0xCCCC:
            self.iwdg_running = True
            self.iwdg_unlocked = False
            self.iwdg_reload_at = self.cycles
            self._iwdg_rlr_live = self.iwdg_rlr
            self._iwdg_pr_live = self.iwdg_pr

    def iwdg_timeout_s(self) -> float:
        return (self._iwdg_rlr_live + 1) * (4 << self._iwdg_pr_live) / self.lsi_hz

    def _iwdg_expiry(self) -> int | None:
        if not self.iwdg_running:
            return None
        return self.iwdg_reload_at + int(self.iwdg_timeout_s() * self.hclk_hz())

    # ------------------------------------------------------------------ timers
    def _tim_read(self, n: int, off: int) -> int:
        r = self.tim[n]
        if off == 0x24:
            if n == 5 and r.get(0, 0) & 1:
                c0, v0 = self.tim5_origin
                psc = r.get("psc_live", 0)
                ticks = (self.cycles - c0) * self.apb1_timer_hz() // self.hclk_hz() // (psc + 1)
                return (v0 + ticks) & 0xFFFFFFFF
            return r.get(0x24, 0)
        return r.get(off, 0)

    def _tim_write(self, n: int, off: int, v: int) -> None:
        r = self.tim[n]
        if n == 5 and off in (0x00, 0x24, 0x14):
            cur = self._tim_read(5, 0x24)
            if off == 0x14 and v & 1:  # UG: load PSC, clear CNT
                r["psc_live"] = r.get(0x28, 0)
                cur = 0
            if off == 0x24:
                cur = v
            r[0x24] = cur
            if off == 0x00:
                r[0x00] = v
                r.setdefault("psc_live", r.get(0x28, 0))
            self.tim5_origin = (self.cycles, cur)
            return
        if off == 0x14 and v & 1:
            r["ug"] = r.get("ug", 0) + 1
            r["ccr1_live"] = r.get(0x34, 0)
            r["arr_live"] = r.get(0x2C, 0)
            return
        r[off] = v

    def move_encoder(self, n: int, delta: int) -> None:
        """Turn the shaft on encoder timer n by `delta` quadrature counts (x4 mode)."""
        r = self.tim[n]
        assert r.get(0x08, 0) & 7 == 3, "timer not in encoder mode 3"
        assert r.get(0x00, 0) & 1, "timer not counting"
        period = r.get(0x2C, 0xFFFF) + 1
        r[0x24] = (r.get(0x24, 0) + delta) % period

    # ------------------------------------------------------------------ USART
    def _uart_byte_cycles(self, u: Uart) -> int:
        if self.emulator:
            return EMU_BYTE_CYCLES
        brr = u.regs.get(0x08, 0) or 1
        # oversampling 16: baud = f_pclk / USARTDIV = f_pclk * 16 / (16 * USARTDIV) = f_pclk / BRR
        baud = self.apb_hz(2 if u.n == 1 else 1) / brr
        return int(10 / baud * self.hclk_hz())

    def uart_baud(self, n: int) -> float:
        u = self.uarts[n]
        return self.apb_hz(2 if n == 1 else 1) / u.regs[0x08]

    def _uart_sr(self, u: Uart) -> int:
        sr = u.regs[0x00]
        if self.cycles >= u.tx_busy_until:
            sr |= 0xC0  # TXE, TC
        else:
            sr &= ~0xC0
        return sr

    def _uart_rx_due(self, u: Uart) -> None:
        while u.rx_queue and u.rx_queue[0][0] <= self.cycles and u.regs.get(0x0C, 0) & (1 << 2):
            if self.emulator and u.regs[0x00] & (1 << 5):
                break  # QEMU: the chardev waits until DR is read
            _, byte = u.rx_queue.pop(0)
            if u.regs[0x00] & (1 << 5):
                u.regs[0x00] |= 1 << 3  # ORE: the previous byte was not read in time
                u.overruns += 1
            else:
                u.rx_data = byte
                u.regs[0x00] |= 1 << 5

    def _uart_read(self, u: Uart, off: int) -> int:
        self._uart_rx_due(u)
        if off == 0x00:
            return self._uart_sr(u)
        if off == 0x04:
            u.regs[0x00] &= ~((1 << 5) | (1 << 3))
            return u.rx_data
        return u.regs.get(off, 0)

    def _uart_write(self, u: Uart, off: int, v: int) -> None:
        if off == 0x04:
            if self.cycles < u.tx_busy_until:
                u.lost_tx = getattr(u, "lost_tx", 0) + 1  # written while not empty: the byte is lost
                return
            u.tx_bytes.append(v & 0xFF)
            u.tx_busy_until = self.cycles + self._uart_byte_cycles(u)
            return
        u.regs[off] = v

    def send_to_board(self, n: int, data: bytes, *, start_s: float | None = None, gap_s: float = 0.0) -> None:
        """Bytes on the wire into USART n, back to back at the configured baud (plus `gap_s`)."""
        u = self.uarts[n]
        t = self.cycles if start_s is None else self.cyc(start_s)
        if u.rx_queue:
            t = max(t, u.rx_queue[-1][0])
        step = self._uart_byte_cycles(u) + self.cyc(gap_s)
        for b in data:
            t += step
            u.rx_queue.append((t, b))

    # ------------------------------------------------------------------ system control space
    def _scs_read(self, uc, offset, size, _ud):
        addr = SCS_BASE + offset
        if addr == 0xE000E010:
            v = self.syst_csr
            return v
        if addr == 0xE000E014:
            return self.syst_rvr
        if addr == 0xE000E018:
            if not self.syst_csr & 1:
                return 0
            period = self.syst_rvr + 1
            elapsed = (self.cycles - self.syst_origin) % period
            return (self.syst_rvr - elapsed) & 0xFFFFFF
        v = self.scs.get(addr & ~3, 0)
        return (v >> (8 * (addr & 3))) & ((1 << (8 * size)) - 1)

    def _scs_write(self, uc, offset, size, value, _ud):
        self._check_at = 0
        addr = SCS_BASE + offset
        if addr == 0xE000E010:
            if value & 1 and not self.syst_csr & 1:
                self.syst_origin = self.cycles
                self.syst_next = self.cycles + self.syst_rvr + 1
            self.syst_csr = value
            return
        if addr == 0xE000E014:
            self.syst_rvr = value & 0xFFFFFF
            return
        if addr == 0xE000E018:
            self.syst_origin = self.cycles
            self.syst_next = self.cycles + self.syst_rvr + 1
            return
        if 0xE000E100 <= addr < 0xE000E120:
            for bit in range(32):
                if value >> bit & 1:
                    self.nvic_enabled.add((addr - 0xE000E100) * 8 + bit)
            return
        if 0xE000E180 <= addr < 0xE000E1A0:
            for bit in range(32):
                if value >> bit & 1:
                    self.nvic_enabled.discard((addr - 0xE000E180) * 8 + bit)
            return
        if size == 4:
            self.scs[addr] = value
        else:
            base = addr & ~3
            sh = 8 * (addr & 3)
            old = self.scs.get(base, 0)
            mask = ((1 << (8 * size)) - 1) << sh
            self.scs[base] = (old & ~mask) | ((value << sh) & mask)

    def _dbg_read(self, uc, offset, size, _ud):
        return self.dbg.get(offset, 0)

    def _dbg_write(self, uc, offset, size, value, _ud):
        self.dbg[offset] = value

    # ------------------------------------------------------------------ execution
    def _pending_irq(self) -> str | None:
        if self.syst_csr & 3 == 3 and self.cycles >= self.syst_next:
            self.syst_pending = True
            period = self.syst_rvr + 1
            while self.syst_next <= self.cycles:
                self.syst_next += period
        if self.syst_pending:
            return "systick"
        for n, u in self.uarts.items():
            if USART_IRQ[n] in self.nvic_enabled:
                self._uart_rx_due(u)
                cr1 = u.regs.get(0x0C, 0)
                sr = self._uart_sr(u)
                if (cr1 & (1 << 5) and sr & ((1 << 5) | (1 << 3))) or (cr1 & (1 << 7) and sr & (1 << 7)):
                    return f"usart{n}"
        return None

    def _on_insn(self, uc, addr, size, _ud):
        self.cycles += 1
        if self.cycles < self._check_at:
            return
        exp = self._iwdg_expiry()
        if exp is not None and self.cycles >= exp:
            self._pending_exc = WatchdogReset(f"IWDG reset at {self.seconds():.6f} s")
            uc.emu_stop()
            return
        if self._pending_irq():
            if not self.in_irq and uc.reg_read(A.UC_ARM_REG_PRIMASK) == 0:
                self._irq_now = True
                uc.emu_stop()
            self._check_at = self.cycles + 1  # pending but masked: look again after each instruction
            return
        nxt = self._next_event_cycle()
        self._check_at = nxt if nxt is not None else 1 << 62

    def _next_event_cycle(self, after: int = -1) -> int | None:
        cands = []
        if self.syst_csr & 3 == 3:
            nxt = self.syst_next
            while nxt <= after:
                nxt += self.syst_rvr + 1
            cands.append(nxt)
        for n, u in self.uarts.items():
            if u.rx_queue and USART_IRQ[n] in self.nvic_enabled:
                cands.append(u.rx_queue[0][0])
            if u.tx_busy_until > self.cycles and USART_IRQ[n] in self.nvic_enabled:
                cands.append(u.tx_busy_until)
        exp = self._iwdg_expiry()
        if exp is not None:
            cands.append(exp)
        cands = [c for c in cands if c > after]
        return min(cands) if cands else None

    def _take_irq(self, which: str) -> None:
        handler = {"systick": "SysTick_Handler"}.get(which) or f"USART{which[-1]}_IRQHandler"
        if which == "systick":
            self.syst_pending = False
        self.irq_count["systick" if which == "systick" else "usart"] += 1
        ctx = self.uc.context_save()
        sp = (self.uc.reg_read(A.UC_ARM_REG_SP) - 0x80) & ~7  # below the interrupted frame
        self.in_irq = True
        try:
            self._run(self.sym[handler], sp, [], until=IRQ_STUB)
        finally:
            self.in_irq = False
        self.uc.context_restore(ctx)
        self._check_at = 0

    def _run(self, pc: int, sp: int | None, args, until: int, max_insns: int = 50_000_000) -> None:
        uc = self.uc
        self._check_at = 0
        if sp is not None:
            uc.reg_write(A.UC_ARM_REG_SP, sp)
        for i, a in enumerate(args):
            uc.reg_write(A.UC_ARM_REG_R0 + i, a & 0xFFFFFFFF)
        uc.reg_write(A.UC_ARM_REG_LR, until | 1)
        pc |= 1
        start = self.cycles
        while True:
            self._pending_exc = None
            self._irq_now = False
            try:
                uc.emu_start(pc, until)
            except UcError as exc:
                raise RuntimeError(f"emulation fault at pc=0x{uc.reg_read(A.UC_ARM_REG_PC):08X}: {exc}") from None
            if self._pending_exc is not None:
                raise self._pending_exc
            cur = uc.reg_read(A.UC_ARM_REG_PC)
            if cur == until:
                return
            if self.cycles - start > max_insns:
                raise RuntimeError(f"no return after {max_insns} instructions (pc=0x{cur:08X})")
            if self._irq_now:
                self._take_irq(self._pending_irq())
                pc = cur | 1
                continue
            # stopped by WFI (unicorn ends the run after it; pc is the next instruction)
            if struct.unpack("<H", uc.mem_read(cur - 2, 2))[0] == 0xBF30:
                which = self._pending_irq()
                masked = uc.reg_read(A.UC_ARM_REG_PRIMASK) != 0
                taken = sum(self.irq_count.values())
                if which is not None and masked:
                    # WFI returns at once on a pending interrupt even while masked. Reaching the
                    # same WFI again with nothing taken in between is a parked loop spinning on
                    # it: let time run to the next event instead of spinning instruction by
                    # instruction.
                    if self._last_masked_wfi == (cur, taken):
                        nxt = self._next_event_cycle(after=self.cycles)
                        if nxt is None:
                            raise Halted(f"parked at pc=0x{cur:08X}")
                        self.cycles = max(self.cycles + 1, nxt)
                        if self._iwdg_expiry() is not None and self.cycles >= self._iwdg_expiry():
                            raise WatchdogReset(f"IWDG reset at {self.seconds():.6f} s")
                    self._last_masked_wfi = (cur, taken)
                    pc = cur | 1
                    continue
                if which is None:
                    nxt = self._next_event_cycle()
                    if nxt is None:
                        raise Halted(f"WFI with nothing to wake it (pc=0x{cur:08X})")
                    if nxt > self.cycles:
                        self.cycles = nxt
                    which = self._pending_irq()
                if uc.reg_read(A.UC_ARM_REG_PRIMASK) == 0 and which is not None:
                    self._take_irq(which)
                elif self._iwdg_expiry() is not None and self.cycles >= self._iwdg_expiry():
                    raise WatchdogReset(f"IWDG reset at {self.seconds():.6f} s")
                pc = cur | 1
                continue
            raise RuntimeError(f"emulation stopped at pc=0x{cur:08X}")

    def call(self, name: str, *args: int, max_insns: int = 50_000_000) -> int:
        """Call a firmware function (AAPCS, up to 4 integer/pointer arguments); returns r0."""
        self._run(self.sym[name], self.sp_top, list(args), until=RET_STUB, max_insns=max_insns)
        return self.uc.reg_read(A.UC_ARM_REG_R0)

    def call64(self, name: str, *args: int) -> int:
        self.call(name, *args)
        return self.uc.reg_read(A.UC_ARM_REG_R0) | (self.uc.reg_read(A.UC_ARM_REG_R1) << 32)

    # ------------------------------------------------------------------ memory helpers
    def scratch(self, offset: int, data: bytes) -> int:
        addr = SCRATCH + 0x100 + offset
        self.uc.mem_write(addr, data)
        return addr

    def read(self, addr: int, n: int) -> bytes:
        return bytes(self.uc.mem_read(addr, n))

    def board_init(
        self,
        *,
        tick_hz=1000,
        frame_hz=50,
        neutral_ns=1_500_000,
        min_ns=1_180_000,
        max_ns=1_820_000,
        baud=2_000_000,
        mode=0,
    ) -> int:
        cfg = struct.pack("<7I", mode, tick_hz, frame_hz, neutral_ns, min_ns, max_ns, baud)
        rc = self.call("board_init", self.scratch(0, cfg))
        return rc - (1 << 32) if rc & 0x80000000 else rc
