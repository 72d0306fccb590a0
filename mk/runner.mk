# (named runner.mk so it is included after firmware.mk and hostsim.mk, whose variables it uses)
# The host board and the host-in-the-loop runner: firmware core (float or fixed build) + host
# board + hostsim in one process (build/host/aeroctl-sim, build/host/aeroctl-sim-fixed).

HOSTB_DIR := firmware/board/host
HOSTB_B := $(BUILD)/host/board
HOSTB_SRCS := board_host gainfile host_glue sim_metrics
HOSTB_CFLAGS := $(CSTD_FLAGS) -O3 -g -I$(CORE_DIR) -Iprotocol/c -Ifirmware/board -I$(HOSTB_DIR) -Ihostsim/include
HOSTB_HDRS := $(wildcard $(HOSTB_DIR)/*.h) firmware/board/board.h hostsim/include/plant.h $(CORE_HDRS)
SIM_RUNNER := $(BUILD)/host/aeroctl-sim
SIM_RUNNER_FIXED := $(BUILD)/host/aeroctl-sim-fixed

$(HOSTB_B)/%.o: $(HOSTB_DIR)/%.c $(HOSTB_HDRS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) -c $< -o $@

# what every board shares: the storage adapters and the rig side of the board config
$(HOSTB_B)/board_storage.o $(HOSTB_B)/board_rig.o: $(HOSTB_B)/%.o: firmware/board/%.c firmware/board/%.h $(HOSTB_HDRS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(HOSTB_CFLAGS) -c $< -o $@

$(SIM_RUNNER): $(HOSTB_B)/main_sim.o $(patsubst %,$(HOSTB_B)/%.o,$(HOSTB_SRCS)) $(HOSTB_B)/board_storage.o $(HOSTB_B)/board_rig.o $(CORE_LIB_FLOAT) $(HOSTSIM_A)
	$(Q)g++ -static-libstdc++ -static-libgcc -o $@.tmp $^ -lm && mv $@.tmp $@
$(SIM_RUNNER_FIXED): $(HOSTB_B)/main_sim.o $(patsubst %,$(HOSTB_B)/%.o,$(HOSTB_SRCS)) $(HOSTB_B)/board_storage.o $(HOSTB_B)/board_rig.o $(CORE_LIB_FIXED) $(HOSTSIM_A)
	$(Q)g++ -static-libstdc++ -static-libgcc -o $@.tmp $^ -lm && mv $@.tmp $@

.PHONY: sim-runner
sim-runner: $(SIM_RUNNER) $(SIM_RUNNER_FIXED) ## build the host-in-the-loop runner (firmware host build + hostsim)

TEST_DEPS += $(SIM_RUNNER) $(SIM_RUNNER_FIXED)
