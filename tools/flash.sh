#!/usr/bin/env bash
# flash.sh: write an ELF to an STM32F4 through a debug probe (pyOCD or OpenOCD), one clear line on failure.
# Uses the ELF (not the .bin) so only loaded sections are written and sectors 1-3 (gain slots, replay floor) survive.
# flash.sh --at ADDR FILE.bin writes a raw image at ADDR instead (the link key record, sector 11).
set -uo pipefail
addr=""
if [ "${1:-}" = "--at" ]; then addr=${2:?usage: flash.sh --at ADDR file.bin}; shift 2; fi
elf=${1:?usage: flash.sh firmware.elf | flash.sh --at ADDR file.bin}
if [ ! -f "$elf" ]; then echo "flash: $elf not found (run make firmware)" >&2; exit 1; fi
log=$(mktemp); trap 'rm -f "$log"' EXIT
if command -v pyocd >/dev/null 2>&1; then
  if ! pyocd list 2>/dev/null | grep -qE '^\s*[0-9]+\s'; then
    echo "flash: no debug probe attached (pyocd list found none)" >&2; exit 1
  fi
  if pyocd flash -t stm32f405rg ${addr:+--base-address "$addr"} "$elf" >"$log" 2>&1; then echo "flash: wrote $elf (pyocd)"; exit 0; fi
  echo "flash: pyocd failed: $(grep -iE 'error|fail' "$log" | head -n1)" >&2; exit 1
elif command -v openocd >/dev/null 2>&1; then
  if openocd -f interface/stlink.cfg -f target/stm32f4x.cfg \
       -c "program $elf ${addr} verify reset exit" >"$log" 2>&1; then
    echo "flash: wrote $elf (openocd)"; exit 0
  fi
  if grep -qiE 'open failed|no device found|unable to find|LIBUSB_ERROR' "$log"; then
    echo "flash: no debug probe attached (openocd found no ST-Link)" >&2
  else
    echo "flash: openocd failed: $(grep -iE 'error' "$log" | head -n1)" >&2
  fi
  exit 1
else
  echo "flash: no flashing tool: install openocd or pyocd (neither is on PATH)" >&2; exit 1
fi
