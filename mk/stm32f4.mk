# STM32F4 board: `make firmware` (ELF/BIN/HEX + map, size and worst stack users), `make flash`,
# the board self-test image used by tests/firmware/board/stm32f4, and the host unit test of the byte ring.

.PHONY: firmware flash flash-key firmware-selftest

F4_DIR := firmware/board/stm32f4
F4_OUT := $(BUILD)/stm32f4
ARM_CC := arm-none-eabi-gcc
ARM_SIZE := arm-none-eabi-size
ARM_OBJCOPY := arm-none-eabi-objcopy
F4_ARCH := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
F4_CFLAGS = $(F4_ARCH) $(CSTD_FLAGS) -O2 -g -fstack-usage -fcallgraph-info=su -ffunction-sections -fdata-sections \
  -fno-common -MMD -MP -I$(F4_DIR) -Ifirmware/board -Ifirmware/core -I$(BUILD)/gen $(PROTO_CFLAGS)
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
F4_FW_OBJ = $(patsubst %.c,$(F4_OUT)/obj/%.o,$(F4_FW_SRC) $(call F4_CORE_SRC,$(CORE_FLOAT)))
F4_FX_OBJ = $(patsubst %.c,$(F4_OUT)/obj/%.o,$(F4_FW_SRC) $(call F4_CORE_SRC,$(CORE_FIXED)))
F4_ST_OBJ := $(patsubst %.c,$(F4_OUT)/obj/%.o,$(F4_BOARD_SRC) $(F4_DIR)/main_selftest.c)
# Tick-cost measurement images (mk/qemu.mk runs them): board + core + main_tickcost.c.
F4_TC_SRC := $(F4_BOARD_SRC) $(F4_DIR)/main_tickcost.c protocol/c/sha256.c
F4_TC_OBJ = $(patsubst %.c,$(F4_OUT)/obj/%.o,$(F4_TC_SRC) $(call F4_CORE_SRC,$(CORE_FLOAT)))
F4_TCX_OBJ = $(patsubst %.c,$(F4_OUT)/obj/%.o,$(F4_TC_SRC) $(call F4_CORE_SRC,$(CORE_FIXED)))

$(F4_OUT)/obj/%.o: %.c mk/stm32f4.mk | $(SETUP) $(PROTO_GEN_STAMP)
	@mkdir -p $(dir $@)
	$(Q)$(ARM_CC) $(F4_CFLAGS) -c $< -o $@

# main.c and main_tickcost.c take the rig parameters from the generated header (mk/firmware.mk: RIG_GEN).
$(F4_OUT)/obj/$(F4_DIR)/main.o $(F4_OUT)/obj/$(F4_DIR)/main_tickcost.o: $(F4_OUT)/obj/%.o: %.c $(BUILD)/gen/rig_config.h mk/stm32f4.mk | $(SETUP) $(PROTO_GEN_STAMP)
	@mkdir -p $(dir $@)
	$(Q)$(ARM_CC) $(F4_CFLAGS) -c $< -o $@

# Link, then refuse an image that pulled in the heap.
define f4_link
	$(Q)$(ARM_CC) $(F4_LDFLAGS) -Wl,-Map=$(basename $@).map $(1) -lm -o $@
	$(Q)if arm-none-eabi-nm $@ | grep -qwE '_?(malloc|free|_malloc_r|_free_r|_sbrk)$$'; then \
	  echo "error: $@ links malloc/free"; rm -f $@; exit 1; fi
endef

$(F4_OUT)/firmware.elf: $(F4_FW_OBJ) $(F4_DIR)/stm32f405.ld
	$(call f4_link,$(F4_FW_OBJ))

$(F4_OUT)/firmware-fixed.elf: $(F4_FX_OBJ) $(F4_DIR)/stm32f405.ld
	$(call f4_link,$(F4_FX_OBJ))

$(F4_OUT)/selftest.elf: $(F4_ST_OBJ) $(F4_DIR)/stm32f405.ld
	$(call f4_link,$(F4_ST_OBJ))

$(F4_OUT)/tickcost.elf: $(F4_TC_OBJ) $(F4_DIR)/stm32f405.ld
	$(call f4_link,$(F4_TC_OBJ))

$(F4_OUT)/tickcost-fixed.elf: $(F4_TCX_OBJ) $(F4_DIR)/stm32f405.ld
	$(call f4_link,$(F4_TCX_OBJ))

$(F4_OUT)/%.bin: $(F4_OUT)/%.elf
	$(Q)$(ARM_OBJCOPY) -O binary $< $@

$(F4_OUT)/%.hex: $(F4_OUT)/%.elf
	$(Q)$(ARM_OBJCOPY) -O ihex $< $@

firmware: $(F4_OUT)/firmware.elf $(F4_OUT)/firmware.bin $(F4_OUT)/firmware.hex $(F4_OUT)/firmware-fixed.elf ## build the STM32F4 firmware, float and fixed (ELF/BIN/HEX, map), print size and worst stack users
	$(Q)$(ARM_SIZE) $(F4_OUT)/firmware.elf $(F4_OUT)/firmware-fixed.elf
	$(Q)echo "worst stack users (bytes, from -fstack-usage):"; \
	  cat $(patsubst %.o,%.su,$(sort $(F4_FW_OBJ) $(F4_FX_OBJ))) | sort -t$$'\t' -k2,2nr | head -n 8 | \
	  awk -F'\t' '{printf "  %6s  %-10s %s\n", $$2, $$3, $$1}'

firmware-selftest: $(F4_OUT)/selftest.elf ## build the STM32F4 board self-test image (what tests/firmware/board/stm32f4 boots in QEMU)
	$(Q)$(ARM_SIZE) $<

flash: $(F4_OUT)/firmware.elf ## write the firmware to a board through a debug probe (OpenOCD or pyOCD)
	$(Q)tools/flash.sh $<

# The board refuses every signed command until its key record (flash sector 11) holds the rig key.
# The address is the image's _key_record symbol (the linker script's KEYREC): one place.
flash-key: $(SETUP) ## write the rig key (KEY_FILE=FILE, else $AEROCTL_KEY_FILE) into the board's key record (sector 11)
	$(Q)k="$${KEY_FILE:-$${AEROCTL_KEY_FILE:-}}"; if [ -z "$$k" ]; then \
	  echo "flash-key: give the rig key: make flash-key KEY_FILE=~/.aeroctl/rig.key" >&2; exit 2; fi; \
	  a=$$(arm-none-eabi-nm $(F4_OUT)/firmware.elf 2>/dev/null | awk '$$3 == "_key_record" {print "0x" $$1}'); \
	  if [ -z "$$a" ]; then echo "flash-key: no _key_record in $(F4_OUT)/firmware.elf (make firmware first)" >&2; exit 2; fi; \
	  $(PY) -m aeroctl.keyrecord "$$k" $(F4_OUT)/key_record.bin >/dev/null && \
	  tools/flash.sh --at "$$a" $(F4_OUT)/key_record.bin

# dependency files of today's objects only: a stale .d of a source that moved away (left in an
# old build/) would name that source as a prerequisite and stop every build that needs its object
-include $(patsubst %.o,%.d,$(sort $(F4_FW_OBJ) $(F4_FX_OBJ) $(F4_ST_OBJ) $(F4_TC_OBJ) $(F4_TCX_OBJ)))

# Host unit test of the ring buffer (plain C, sanitizers).
F4_RING_TEST := $(BUILD)/tests/firmware/board/stm32f4/test_board_ring
$(F4_RING_TEST): tests/firmware/board/stm32f4/test_board_ring.c $(F4_DIR)/board_ring.c $(F4_DIR)/board_ring.h | $(SETUP)
	@mkdir -p $(dir $@)
	$(Q)$(CC) $(CSTD_FLAGS) $(SAN_FLAGS) -g -I$(F4_DIR) tests/firmware/board/stm32f4/test_board_ring.c \
	  $(F4_DIR)/board_ring.c -lcmocka -lpthread -o $@

CTESTS += $(F4_RING_TEST)
TEST_DEPS += $(F4_OUT)/firmware.elf $(F4_OUT)/firmware-fixed.elf $(F4_OUT)/selftest.elf
