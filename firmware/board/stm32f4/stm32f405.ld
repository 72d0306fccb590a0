/* stm32f405.ld: memory map of the STM32F405 (1 MiB flash, 128 KiB SRAM) for the aeroctl firmware. */
/* Flash sectors 0-3 are 16 KiB, 4 is 64 KiB, 5-11 are 128 KiB (RM0090 table 5). Sector 0 holds
 * only the vector table (the reset vector and VTOR point at it; its entries are absolute
 * addresses into the code, wherever that starts); sectors 1 and 2 are the A/B gain slots and
 * sector 3 is the replay-floor region (firmware/core/replay_store.h). None of them is linked
 * into, so flashing the ELF or HEX leaves stored gains and the floor alone (the raw .bin spans
 * them and overwrites them). Code starts at sector 4 (0x08010000). Sector 11 (the last 128 KiB)
 * holds the link key record (README, "Link key"): never linked into either, written once per
 * rig by provisioning (or, in emulation, by QEMU's generic loader from a throwaway key file). */
/* MEMORY (FLASH_VEC, FLASH, KEYREC, RAM) and the gain-slot / replay symbols come from the board
 * profile (aeroctl.boardcodegen: build/gen/board/<BOARD>/board_memory.ld, found through -L). */
INCLUDE board_memory.ld

ENTRY(Reset_Handler)

_min_stack_bytes = 8K;
_estack = ORIGIN(RAM) + LENGTH(RAM);
_key_record = ORIGIN(KEYREC);

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH_VEC

  .text :
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

  .data :
  {
    . = ALIGN(4);
    _sdata = .;
    *(.data .data.*)
    . = ALIGN(4);
    _edata = .;
  } > RAM AT > FLASH
  _sidata = LOADADDR(.data);

  .bss (NOLOAD) :
  {
    . = ALIGN(4);
    _sbss = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    _ebss = .;
  } > RAM

  /* Fails the link when static data leaves less than _min_stack_bytes for the stack. */
  .stack_reserve (NOLOAD) :
  {
    . = ALIGN(8);
    . = . + _min_stack_bytes;
  } > RAM

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
