# The ARM binary in QEMU: the instruction-counting TCG plugin, the tick-cost
# measurement (make tick-cost / tick-cost-record) and the test prerequisites of tests/firmware/board/stm32f4.
# The tick-cost images themselves are linked by mk/stm32f4.mk (build/stm32f4/tickcost*.elf).

.PHONY: tick-cost tick-cost-record qemu-plugin plant-server

QEMU_PLUGIN_DIR := tools/qemu-plugin
QEMU_PLUGIN_SO := $(BUILD)/qemu-plugin/insn_window.so
TICK_COST_JSON := tests/firmware/board/stm32f4/tick_cost.json
TICK_COST_ELFS := $(BUILD)/stm32f4/tickcost.elf $(BUILD)/stm32f4/tickcost-fixed.elf
TICK_COST_ARGS = --plugin $(QEMU_PLUGIN_SO) --build float=$(BUILD)/stm32f4/tickcost.elf \
  --build fixed=$(BUILD)/stm32f4/tickcost-fixed.elf \
  --size $(BUILD)/stm32f4/firmware.elf --size $(BUILD)/stm32f4/firmware-fixed.elf \
  --su $(patsubst %.o,%.su,$(sort $(F4_FW_OBJ))) --ci $(patsubst %.o,%.ci,$(sort $(F4_FW_OBJ)))

# A host shared object loaded by qemu-system-arm; the API symbols resolve from QEMU itself.
$(QEMU_PLUGIN_SO): $(QEMU_PLUGIN_DIR)/insn_window.c $(QEMU_PLUGIN_DIR)/qemu_plugin_api.h | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O2 -fPIC -shared -fvisibility=hidden -o $@.tmp $< && mv -f $@.tmp $@

qemu-plugin: $(QEMU_PLUGIN_SO) ## build the QEMU instruction-window counting plugin (build/qemu-plugin/insn_window.so)

tick-cost: $(QEMU_PLUGIN_SO) $(TICK_COST_ELFS) $(BUILD)/stm32f4/firmware.elf $(BUILD)/stm32f4/firmware-fixed.elf ## ARM instructions per armed control tick (float and fixed) in QEMU, flash/RAM size, largest stack frames
	$(Q)$(PY) $(QEMU_PLUGIN_DIR)/tick_cost.py $(TICK_COST_ARGS)

tick-cost-record: $(QEMU_PLUGIN_SO) $(TICK_COST_ELFS) $(BUILD)/stm32f4/firmware.elf $(BUILD)/stm32f4/firmware-fixed.elf ## measure like tick-cost and rewrite tests/firmware/board/stm32f4/tick_cost.json (the test's reference)
	$(Q)$(PY) $(QEMU_PLUGIN_DIR)/tick_cost.py $(TICK_COST_ARGS) --record $(TICK_COST_JSON)

TEST_DEPS += $(QEMU_PLUGIN_SO) $(TICK_COST_ELFS)

# The plant server: hostsim + the protocol's C framing, talking HIL frames over a serial link.
PLANT_SERVER := $(BUILD)/host/plant_server
$(PLANT_SERVER): hostsim/server/plant_server.c $(HOSTSIM_A) $(PROTO_GEN_STAMP) $(PROTO_SRCS) $(PROTO_HDRS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -D_DEFAULT_SOURCE -O2 -g -Ihostsim/include $(PROTO_CFLAGS) $< $(PROTO_SRCS) \
	  $(HOSTSIM_A) -lstdc++ -lm -o $@.tmp && mv -f $@.tmp $@

plant-server: $(PLANT_SERVER) ## build the plant server (build/host/plant_server: hostsim over HIL frames on a serial link)

TEST_DEPS += $(PLANT_SERVER)
