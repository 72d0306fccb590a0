# STM32F4 boards: `make firmware [BOARD=NAME]` (ELF/BIN/HEX + map, size and worst stack users),
# `make flash`, the board self-test image used by tests/firmware/board/stm32f4, and the host unit test of the
# byte ring. A board is a file firmware/board/stm32f4/boards/NAME.toml (pins, crystal, flash
# layout); aeroctl.boardcodegen renders it into build/gen/board/NAME/ (board_profile.h, the
# linker's board_memory.ld) and refuses a clock tree outside the datasheet's limits.
# The default board, netduinoplus2, is the one QEMU emulates: its images live in build/stm32f4/
# (what tests/firmware/board/stm32f4 and `make sim-qemu` boot); any other board builds into build/stm32f4-NAME/.

.PHONY: firmware flash flash-key firmware-selftest firmware-boards

F4_DIR := firmware/board/stm32f4
F4_BOARDS := $(sort $(notdir $(basename $(wildcard $(F4_DIR)/boards/*.toml))))
F4_DEFAULT_BOARD := netduinoplus2
BOARD ?= $(F4_DEFAULT_BOARD)
ifeq ($(filter $(BOARD),$(F4_BOARDS)),)
$(error BOARD=$(BOARD): no board file $(F4_DIR)/boards/$(BOARD).toml (boards: $(F4_BOARDS)))
endif
f4_out = $(if $(filter $(F4_DEFAULT_BOARD),$(1)),$(BUILD)/stm32f4,$(BUILD)/stm32f4-$(1))
f4_gen = $(BUILD)/gen/board/$(1)
F4_OUT := $(call f4_out,$(BOARD))

ARM_CC := arm-none-eabi-gcc
ARM_SIZE := arm-none-eabi-size
ARM_OBJCOPY := arm-none-eabi-objcopy
F4_ARCH := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
F4_CFLAGS = $(F4_ARCH) $(CSTD_FLAGS) -O2 -g -fstack-usage -fcallgraph-info=su -ffunction-sections -fdata-sections \
  -fno-common -MMD -MP -I$(F4_DIR) -Ifirmware/board -Ifirmware/core -I$(BUILD)/gen $(PROTO_CFLAGS)
# Per-source extras, F4_CFLAGS_<source name>. obs_fixed.c: GCC 12's partial redundancy
# elimination keeps each x^_j the row pairs share as a 64-bit value (a 64 x 64 multiply instead of
# one SMLAL) and its first scheduling pass loads x^_j again for the second row; without the two
# the fixed observer step is ~1,230 instead of ~1,490 Cortex-M4 instructions (the same code,
# moved: the results do not change).
F4_CFLAGS_obs_fixed := -fno-tree-pre -fno-schedule-insns
F4_LDFLAGS := $(F4_ARCH) --specs=nano.specs --specs=nosys.specs -nostartfiles -Wl,--gc-sections \
  -T $(F4_DIR)/stm32f405.ld

# Board sources shared by every image; each image adds its main.
F4_BOARD_SRC := $(F4_DIR)/startup.c $(F4_DIR)/board_stm32f4.c $(F4_DIR)/board_ring.c \
  $(F4_DIR)/semihost.c
# The product image: board + main.c + the portable core, in the float and the fixed build
# (module lists from mk/firmware.mk, so a new core module is picked up here too).
F4_CORE_SRC = $(patsubst %,firmware/core/%.c,$(1))
# main.c runs the core's link layer (firmware/core/link.c) over the protocol's C codec
# (mk/protocol.mk: PROTO_SRCS, protocol/c incl. SHA-256, and the generated LCM C).
F4_FW_SRC = $(F4_BOARD_SRC) $(F4_DIR)/main.c firmware/board/board_storage.c firmware/board/board_rig.c firmware/board/board_tick.c firmware/core/link.c firmware/core/replay_store.c \
  $(PROTO_SRCS)
# Objects of an image under output dir $(1).
f4_fw_obj = $(patsubst %.c,$(1)/obj/%.o,$(F4_FW_SRC) $(call F4_CORE_SRC,$(CORE_FLOAT)))
f4_fx_obj = $(patsubst %.c,$(1)/obj/%.o,$(F4_FW_SRC) $(call F4_CORE_SRC,$(CORE_FIXED)))
f4_st_obj = $(patsubst %.c,$(1)/obj/%.o,$(F4_BOARD_SRC) $(F4_DIR)/main_selftest.c)
# Tick-cost measurement images (mk/qemu.mk runs them): the product image's objects (board,
# tick loop, link, replay store, codec, core) with main_tickcost.c in place of main.c.
F4_TC_SRC = $(filter-out $(F4_DIR)/main.c,$(F4_FW_SRC)) $(F4_DIR)/main_tickcost.c
f4_tc_obj = $(patsubst %.c,$(1)/obj/%.o,$(F4_TC_SRC) $(call F4_CORE_SRC,$(CORE_FLOAT)))
f4_tcx_obj = $(patsubst %.c,$(1)/obj/%.o,$(F4_TC_SRC) $(call F4_CORE_SRC,$(CORE_FIXED)))
# The QEMU board's product objects (mk/qemu.mk reads their stack usage).
F4_FW_OBJ = $(call f4_fw_obj,$(BUILD)/stm32f4)
F4_FX_OBJ = $(call f4_fx_obj,$(BUILD)/stm32f4)

# Link, then refuse an image that pulled in the heap.
define f4_link
	$(Q)$(ARM_CC) $(F4_LDFLAGS) -L$(2) -Wl,-Map=$(basename $@).map $(1) -lm -o $@
	$(Q)if arm-none-eabi-nm $@ | grep -qwE '_?(malloc|free|_malloc_r|_free_r|_sbrk)$$'; then \
	  echo "error: $@ links malloc/free"; rm -f $@; exit 1; fi
endef

# Every rule of one board: $(1) = board name, $(2) = output dir, $(3) = generated dir.
define f4_board_rules
$(3)/board_profile.h: $(F4_DIR)/boards/$(1).toml groundstation/aeroctl/boardcodegen.py | $(SETUP)
	$(Q)$(PY) -m aeroctl.boardcodegen $$< $(3)
$(3)/board_memory.ld: $(3)/board_profile.h ;

$(2)/obj/%.o: %.c mk/stm32f4.mk $(3)/board_profile.h | $(SETUP) $(PROTO_GEN_STAMP)
	@mkdir -p $$(dir $$@)
	$(Q)$(ARM_CC) $$(F4_CFLAGS) $$(F4_CFLAGS_$$(basename $$(notdir $$<))) -I$(3) -c $$< -o $$@

# main.c and main_tickcost.c take the rig parameters from the generated header (mk/firmware.mk: RIG_GEN).
$(2)/obj/$(F4_DIR)/main.o $(2)/obj/$(F4_DIR)/main_tickcost.o: $(2)/obj/%.o: %.c $(BUILD)/gen/rig_config.h $(3)/board_profile.h mk/stm32f4.mk | $(SETUP) $(PROTO_GEN_STAMP)
	@mkdir -p $$(dir $$@)
	$(Q)$(ARM_CC) $$(F4_CFLAGS) -I$(3) -c $$< -o $$@

$(2)/firmware.elf: $(call f4_fw_obj,$(2)) $(F4_DIR)/stm32f405.ld $(3)/board_memory.ld
	$$(call f4_link,$(call f4_fw_obj,$(2)),$(3))
$(2)/firmware-fixed.elf: $(call f4_fx_obj,$(2)) $(F4_DIR)/stm32f405.ld $(3)/board_memory.ld
	$$(call f4_link,$(call f4_fx_obj,$(2)),$(3))
$(2)/selftest.elf: $(call f4_st_obj,$(2)) $(F4_DIR)/stm32f405.ld $(3)/board_memory.ld
	$$(call f4_link,$(call f4_st_obj,$(2)),$(3))
$(2)/tickcost.elf: $(call f4_tc_obj,$(2)) $(F4_DIR)/stm32f405.ld $(3)/board_memory.ld
	$$(call f4_link,$(call f4_tc_obj,$(2)),$(3))
$(2)/tickcost-fixed.elf: $(call f4_tcx_obj,$(2)) $(F4_DIR)/stm32f405.ld $(3)/board_memory.ld
	$$(call f4_link,$(call f4_tcx_obj,$(2)),$(3))
$(2)/%.bin: $(2)/%.elf
	$(Q)$(ARM_OBJCOPY) -O binary $$< $$@
$(2)/%.hex: $(2)/%.elf
	$(Q)$(ARM_OBJCOPY) -O ihex $$< $$@
endef
$(foreach b,$(F4_BOARDS),$(eval $(call f4_board_rules,$(b),$(call f4_out,$(b)),$(call f4_gen,$(b)))))

firmware: $(F4_OUT)/firmware.elf $(F4_OUT)/firmware.bin $(F4_OUT)/firmware.hex $(F4_OUT)/firmware-fixed.elf ## build the STM32F4 firmware for BOARD (default netduinoplus2; boards: firmware/board/stm32f4/boards), float and fixed (ELF/BIN/HEX, map), print size and worst stack users
	$(Q)echo "board $(BOARD): $(F4_OUT)/"
	$(Q)$(ARM_SIZE) $(F4_OUT)/firmware.elf $(F4_OUT)/firmware-fixed.elf
	$(Q)echo "worst stack users (bytes, from -fstack-usage):"; \
	  cat $(patsubst %.o,%.su,$(sort $(call f4_fw_obj,$(F4_OUT)) $(call f4_fx_obj,$(F4_OUT)))) | sort -t$$'\t' -k2,2nr | head -n 8 | \
	  awk -F'\t' '{printf "  %6s  %-10s %s\n", $$2, $$3, $$1}'

firmware-boards: $(foreach b,$(F4_BOARDS),$(call f4_out,$(b))/firmware.elf $(call f4_out,$(b))/firmware-fixed.elf) ## build the firmware (float and fixed) for every board profile
	$(Q)$(ARM_SIZE) $^

firmware-selftest: $(F4_OUT)/selftest.elf ## build the STM32F4 board self-test image (what tests/firmware/board/stm32f4 boots in QEMU)
	$(Q)$(ARM_SIZE) $<

flash: $(F4_OUT)/firmware.elf ## write the BOARD's firmware to a board through a debug probe (OpenOCD or pyOCD)
	$(Q)tools/flash.sh $<

# The board refuses every signed command until its key record (flash sector 11) holds the rig key.
# The address is the image's _key_record symbol (the linker script's KEYREC): one place.
# The record (the raw key) lives in a mktemp -d folder (0700) removed on any exit.
flash-key: $(SETUP) ## write the rig key (KEY_FILE=FILE, else $AEROCTL_KEY_FILE) into the board's key record (sector 11)
	$(Q)k="$${KEY_FILE:-$${AEROCTL_KEY_FILE:-}}"; if [ -z "$$k" ]; then \
	  echo "flash-key: give the rig key: make flash-key KEY_FILE=~/.aeroctl/rig.key" >&2; exit 2; fi; \
	  a=$$(arm-none-eabi-nm $(F4_OUT)/firmware.elf 2>/dev/null | awk '$$3 == "_key_record" {print "0x" $$1}'); \
	  if [ -z "$$a" ]; then echo "flash-key: no _key_record in $(F4_OUT)/firmware.elf (make firmware first)" >&2; exit 2; fi; \
	  d=$$(mktemp -d) && trap 'rm -rf "$$d"' EXIT && \
	  $(PY) -m aeroctl.keyrecord "$$k" "$$d/key_record.bin" >/dev/null && \
	  tools/flash.sh --at "$$a" "$$d/key_record.bin"

# dependency files of today's objects only: a stale .d of a source that moved away (left in an
# old build/) would name that source as a prerequisite and stop every build that needs its object
f4_all_obj = $(call f4_fw_obj,$(1)) $(call f4_fx_obj,$(1)) $(call f4_st_obj,$(1)) $(call f4_tc_obj,$(1)) $(call f4_tcx_obj,$(1))
-include $(patsubst %.o,%.d,$(sort $(foreach b,$(F4_BOARDS),$(call f4_all_obj,$(call f4_out,$(b))))))

# Host unit test of the ring buffer (plain C, sanitizers).
F4_RING_TEST := $(BUILD)/tests/firmware/board/stm32f4/test_board_ring
$(F4_RING_TEST): tests/firmware/board/stm32f4/test_board_ring.c $(F4_DIR)/board_ring.c $(F4_DIR)/board_ring.h | $(SETUP)
	@mkdir -p $(dir $@)
	$(Q)$(CC) $(CSTD_FLAGS) $(SAN_FLAGS) -g -I$(F4_DIR) tests/firmware/board/stm32f4/test_board_ring.c \
	  $(F4_DIR)/board_ring.c -lcmocka -lpthread -o $@

CTESTS += $(F4_RING_TEST)
# The QEMU board's images (tests/firmware/board/stm32f4) and every board's product and self-test
# image (test_board_stm32f4_model.py runs their board layer against modelled peripherals).
TEST_DEPS += $(BUILD)/stm32f4/firmware.elf $(BUILD)/stm32f4/firmware-fixed.elf $(BUILD)/stm32f4/selftest.elf \
  $(foreach b,$(F4_BOARDS),$(call f4_out,$(b))/firmware.elf $(call f4_out,$(b))/selftest.elf)
