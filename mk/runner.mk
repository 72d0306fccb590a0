# (named runner.mk so it is included after firmware.mk and hostsim.mk, whose variables it uses)
# The host board and the host-in-the-loop runner: firmware core (float or fixed build) + host
# board + hostsim in one process (build/host/aeroctl-sim, build/host/aeroctl-sim-fixed).

HOSTB_DIR := firmware/board/host
HOSTB_B := $(BUILD)/host/board
HOSTB_SRCS := board_host host_glue
# the runner's own parts besides main_sim.c's tick loop: options, run-file writer, operator
# script, batch figures, and the gain-set file reader (C++: toml++, as hostsim reads the rig model)
SIM_SRCS := sim_opts sim_runfile sim_operator sim_metrics gainfile
HOSTB_CFLAGS = $(CSTD_FLAGS) -O3 -g -I$(CORE_DIR) -Iprotocol/c -Ifirmware/board -I$(HOSTB_DIR) -Ihostsim/include \
  -I$(BUILD)/gen/lcm_c -I$(BUILD)/gen/proto -I$(LCM_INC)
HOSTB_HDRS := $(wildcard $(HOSTB_DIR)/*.h) firmware/board/board.h hostsim/include/plant.h $(CORE_HDRS)
SIM_RUNNER := $(BUILD)/host/aeroctl-sim
SIM_RUNNER_FIXED := $(BUILD)/host/aeroctl-sim-fixed

$(HOSTB_B)/%.o: $(HOSTB_DIR)/%.c $(HOSTB_HDRS) $(PROTO_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) -c $< -o $@

$(HOSTB_B)/gainfile.o: $(HOSTB_DIR)/gainfile.cpp $(HOSTB_HDRS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)g++ -std=c++17 -Wall -Wextra -Werror -ffp-contract=off -O2 -g -I$(CORE_DIR) -Iprotocol/c -I$(HOSTB_DIR) -c $< -o $@

# what every board shares: the storage adapters, the rig side of the board config and the
# tick loop (which runs the link layer: the protocol's generated headers)
HOSTB_SHARED := $(HOSTB_B)/board_storage.o $(HOSTB_B)/board_rig.o $(HOSTB_B)/board_tick.o
$(HOSTB_SHARED): $(HOSTB_B)/%.o: firmware/board/%.c firmware/board/%.h $(HOSTB_HDRS) $(PROTO_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) -c $< -o $@

# The runner's own objects of the host board, the core and hostsim, compiled for link-time
# optimisation: the runner's link then optimises across them (app_step's parts, the plant's C
# API and the board's plant I/O inline into one tick: ~100 x86 instructions fewer per tick).
# The arithmetic is the same IEEE operations in the same order (-ffp-contract=off, SSE has no
# excess precision), so every result is the same bits. Separate objects (RUNNER_B), so no
# other program's link changes; the ARM builds do not use them.
RUNNER_LTO := -flto=auto
# The observers too: their estimate check inlines into app_step (no call, no spills around it);
# their step is noinline (obs_dispatch.h): inlined into app_step, the float one's unrolled
# 12-state step lost its registers (x^ and the rows' sums spilled: ~100 instructions more per tick).
RUNNER_NO_LTO :=
RUNNER_B := $(BUILD)/host/runner
RUNNER_BOARD := main_sim $(HOSTB_SRCS) $(filter-out gainfile,$(SIM_SRCS))
RUNNER_BOARD_OBJS := $(patsubst %,$(RUNNER_B)/board/%.o,$(RUNNER_BOARD)) \
  $(patsubst %,$(RUNNER_B)/board/%.o,board_storage board_rig board_tick) $(HOSTB_B)/gainfile.o
RUNNER_HOSTSIM_OBJS := $(patsubst hostsim/src/%.cpp,$(RUNNER_B)/hostsim/%.o,$(HOSTSIM_SRCS))
RUNNER_CORE_FLOAT := $(patsubst %,$(RUNNER_B)/core/%.o,$(CORE_FLOAT) $(CORE_EXTRA) $(CORE_PROTO))
RUNNER_CORE_FIXED := $(patsubst %,$(RUNNER_B)/core/%.o,$(CORE_FIXED) $(CORE_EXTRA) $(CORE_PROTO))

$(RUNNER_B)/board/%.o: $(HOSTB_DIR)/%.c $(HOSTB_HDRS) $(PROTO_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) $(RUNNER_LTO) -c $< -o $@
$(RUNNER_B)/board/%.o: firmware/board/%.c firmware/board/%.h $(HOSTB_HDRS) $(PROTO_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) $(RUNNER_LTO) -c $< -o $@
$(RUNNER_B)/core/%.o: $(CORE_DIR)/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) $(if $(filter $(RUNNER_NO_LTO),$*),,$(RUNNER_LTO)) -O3 -g -c $< -o $@
$(RUNNER_B)/core/%.o: protocol/c/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) $(RUNNER_LTO) -O3 -g -c $< -o $@
$(RUNNER_B)/hostsim/%.o: hostsim/src/%.cpp | $(SETUP)
	@mkdir -p $(@D)
	$(Q)g++ $(HOSTSIM_CXXFLAGS) $(RUNNER_LTO) -O3 -g -c $< -o $@
-include $(RUNNER_HOSTSIM_OBJS:.o=.d)
# (archives, so the link takes only the members it needs, as from the core's libraries)
$(RUNNER_B)/libcore_float.a: $(RUNNER_CORE_FLOAT)
	$(Q)rm -f $@.tmp && gcc-ar rcs $@.tmp $^ && mv $@.tmp $@
$(RUNNER_B)/libcore_fixed.a: $(RUNNER_CORE_FIXED)
	$(Q)rm -f $@.tmp && gcc-ar rcs $@.tmp $^ && mv $@.tmp $@

# Linked statically: a scenario per process pays its start-up each time, and the dynamic
# loader's work (mapping and relocating libc and libm) was ~0.37 ms of a 2 ms start.
$(SIM_RUNNER): $(RUNNER_BOARD_OBJS) $(RUNNER_B)/libcore_float.a $(PROTO_LIB) $(RUNNER_HOSTSIM_OBJS)
	$(Q)g++ -static $(RUNNER_LTO) -o $@.tmp $^ -lm && mv $@.tmp $@
$(SIM_RUNNER_FIXED): $(RUNNER_BOARD_OBJS) $(RUNNER_B)/libcore_fixed.a $(PROTO_LIB) $(RUNNER_HOSTSIM_OBJS)
	$(Q)g++ -static $(RUNNER_LTO) -o $@.tmp $^ -lm && mv $@.tmp $@

.PHONY: sim-runner
sim-runner: $(SIM_RUNNER) $(SIM_RUNNER_FIXED) ## build the host-in-the-loop runner (firmware host build + hostsim)

TEST_DEPS += $(SIM_RUNNER) $(SIM_RUNNER_FIXED)
