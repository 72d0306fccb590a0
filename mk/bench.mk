# Benchmarks, not part of `make test`: `make bench` prints one table and writes
# build/bench/results.json (figures and how they were measured: bench/README.md).
# This fragment is included before firmware.mk/hostsim.mk/runner.mk, whose variables are not
# set yet when prerequisites are expanded, so prerequisites name the files literally.

BENCH_DIR := $(BUILD)/bench
BENCH_COST_HOST := $(BENCH_DIR)/cost_host
BENCH_RUNNER := $(BUILD)/host/aeroctl-sim
BENCH_LIBS := $(BUILD)/host/libcore_float.a $(BUILD)/host/libhostsim.a
# the ARM row runs the tick-cost images in QEMU (mk/qemu.mk, mk/stm32f4.mk)
BENCH_ARM := $(BUILD)/qemu-plugin/insn_window.so $(BUILD)/stm32f4/tickcost.elf $(BUILD)/stm32f4/tickcost-fixed.elf

$(BENCH_COST_HOST): bench/cost_host.c $(BENCH_LIBS) $(wildcard firmware/core/*.h) hostsim/include/plant.h | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O2 -Ifirmware/core -Iprotocol/c -Ihostsim/include -c $< -o $@.o
	$(Q)g++ -o $@.tmp $@.o $(BENCH_LIBS) -lm && mv -f $@.tmp $@

# the logger flood's publisher (bench/log_flood.py), linked to the lcm wheel's liblcm
BENCH_LCM_FLOOD := $(BENCH_DIR)/lcm_flood
$(BENCH_LCM_FLOOD): bench/lcm_flood.c | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O2 -I$(LCM_INC) $< -L$(LCM_LIB) -Wl,-rpath,$(LCM_LIB) -llcm -o $@.tmp && mv -f $@.tmp $@

.PHONY: bench bench-quick
bench: $(SETUP) $(BENCH_RUNNER) $(BENCH_COST_HOST) $(BENCH_ARM) $(BENCH_LCM_FLOOD) ## benchmarks: every row measured in this run against the performance targets; build/bench/results.json
	$(Q)$(PY) bench/bench.py --out $(BENCH_DIR)/results.json

bench-quick: $(SETUP) $(BENCH_RUNNER) $(BENCH_COST_HOST) $(BENCH_ARM) $(BENCH_LCM_FLOOD) ## the benchmarks with fewer repetitions and runs (smoke check)
	$(Q)$(PY) bench/bench.py --quick --out $(BENCH_DIR)/quick.json
