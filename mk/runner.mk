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

# Linked statically: a scenario per process pays its start-up each time, and the dynamic
# loader's work (mapping and relocating libc and libm) was ~0.37 ms of a 2 ms start.
$(SIM_RUNNER): $(HOSTB_B)/main_sim.o $(patsubst %,$(HOSTB_B)/%.o,$(HOSTB_SRCS) $(SIM_SRCS)) $(HOSTB_SHARED) $(CORE_LIB_FLOAT) $(PROTO_LIB) $(HOSTSIM_A)
	$(Q)g++ -static -o $@.tmp $^ -lm && mv $@.tmp $@
$(SIM_RUNNER_FIXED): $(HOSTB_B)/main_sim.o $(patsubst %,$(HOSTB_B)/%.o,$(HOSTB_SRCS) $(SIM_SRCS)) $(HOSTB_SHARED) $(CORE_LIB_FIXED) $(PROTO_LIB) $(HOSTSIM_A)
	$(Q)g++ -static -o $@.tmp $^ -lm && mv $@.tmp $@

.PHONY: sim-runner
sim-runner: $(SIM_RUNNER) $(SIM_RUNNER_FIXED) ## build the host-in-the-loop runner (firmware host build + hostsim)

TEST_DEPS += $(SIM_RUNNER) $(SIM_RUNNER_FIXED)
