# firmware/core: the portable control core (pure C11). Host static libs (float and fixed
# numeric builds), shared libs for the Python equivalence tests, ASan/UBSan cmocka tests, and
# the Cortex-M4F compile check with per-function stack usage.
# The core uses the protocol's SHA-256 (protocol/c/sha256.c) for entry digests: its object
# goes into the core libraries (CORE_PROTO), so programs link one archive for the core.

CORE_DIR := firmware/core
CORE_B := $(BUILD)/host/core
CORE_COMMON := app ctl enc exc gains innov obs safety servo
CORE_PROTO := sha256
CORE_FLOAT := $(CORE_COMMON) obs_float ctl_float
CORE_FIXED := $(CORE_COMMON) obs_fixed ctl_fixed
CORE_HDRS := $(wildcard $(CORE_DIR)/*.h protocol/c/*.h)
# The link layer and the rig-text parser are host-lib extras: link needs the protocol's
# generated headers (paths spelled out: protocol.mk is read after this file), app_rig is only
# for host programs; replay_store uses the codec's CRC-32C. Static libs and the ARM check
# include them; the ctypes .so does not.
CORE_GEN_STAMP := $(BUILD)/gen/lcm_c/.stamp $(BUILD)/gen/proto/proto_channels.h
CORE_EXTRA := app_rig link replay_store
CORE_CFLAGS = $(CSTD_FLAGS) -I$(CORE_DIR) -Iprotocol/c -I$(BUILD)/gen/lcm_c -I$(BUILD)/gen/proto -I$(LCM_INC)
# host objects of the core (libs, ctypes .so, sanitizer builds): the fused multiply-add inline
CORE_HOST_CFLAGS = $(CORE_CFLAGS) $(HOST_FMA_FLAGS)

# objects per flavour: $(1) = subdir, $(2) = module list
core_objs = $(patsubst %,$(CORE_B)/$(1)/%.o,$(2))

CORE_LIB_FLOAT := $(BUILD)/host/libcore_float.a
CORE_LIB_FIXED := $(BUILD)/host/libcore_fixed.a
CORE_SO_FLOAT := $(BUILD)/host/libcore_float.so
CORE_SO_FIXED := $(BUILD)/host/libcore_fixed.so
CORE_SAN_FLOAT := $(CORE_B)/san/libcore_float.a
CORE_SAN_FIXED := $(CORE_B)/san/libcore_fixed.a

.PHONY: core core-arm core-test
core: $(CORE_LIB_FLOAT) $(CORE_LIB_FIXED) $(CORE_SO_FLOAT) $(CORE_SO_FIXED) ## build the firmware core host libs (build/host/libcore_{float,fixed}.{a,so})

$(CORE_B)/opt/%.o: $(CORE_DIR)/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O3 -g -c $< -o $@
$(CORE_B)/opt/%.o: protocol/c/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O3 -g -c $< -o $@

$(CORE_B)/pic/%.o: $(CORE_DIR)/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O3 -fPIC -c $< -o $@
$(CORE_B)/pic/%.o: protocol/c/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O3 -fPIC -c $< -o $@

$(CORE_B)/san/obj/%.o: $(CORE_DIR)/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O1 -g $(SAN_FLAGS) -c $< -o $@
$(CORE_B)/san/obj/%.o: protocol/c/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_HOST_CFLAGS) -O1 -g $(SAN_FLAGS) -c $< -o $@

$(CORE_LIB_FLOAT): $(call core_objs,opt,$(CORE_FLOAT) $(CORE_EXTRA) $(CORE_PROTO))
	$(Q)rm -f $@.tmp && ar rcs $@.tmp $^ && mv $@.tmp $@
$(CORE_LIB_FIXED): $(call core_objs,opt,$(CORE_FIXED) $(CORE_EXTRA) $(CORE_PROTO))
	$(Q)rm -f $@.tmp && ar rcs $@.tmp $^ && mv $@.tmp $@
$(CORE_SAN_FLOAT): $(call core_objs,san/obj,$(CORE_FLOAT) $(CORE_EXTRA) $(CORE_PROTO))
	$(Q)rm -f $@ && ar rcs $@ $^
$(CORE_SAN_FIXED): $(call core_objs,san/obj,$(CORE_FIXED) $(CORE_EXTRA) $(CORE_PROTO))
	$(Q)rm -f $@ && ar rcs $@ $^

# The protocol codec (protocol/c + generated LCM C; SHA-256 is in the core libs) as a host
# library for programs that use the link layer: build/host/libproto.a, and an ASan/UBSan copy.
LINK_PROTO_SRCS := $(addprefix protocol/c/,hmac_sha256.c siphash.c proto_crc.c proto_cobs.c proto_frame.c proto_gain.c) \
  $(BUILD)/gen/proto/proto_channels.c \
  $(patsubst protocol/%.lcm,$(BUILD)/gen/lcm_c/aeroctl_msgs_%.c,$(sort $(wildcard protocol/*.lcm)))
LINK_PROTO_HDRS := $(wildcard protocol/c/*.h)
PROTO_LIB := $(BUILD)/host/libproto.a
PROTO_SAN_LIB := $(CORE_B)/san/libproto.a
proto_objs = $(patsubst %.c,$(CORE_B)/$(1)/p/%.o,$(notdir $(LINK_PROTO_SRCS)))
define proto_obj_rules
$(CORE_B)/opt/p/%.o: $(1)/%.c $(LINK_PROTO_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $$(@D)
	$(Q)gcc $$(CORE_CFLAGS) -O2 -g -c $$< -o $$@
$(CORE_B)/san/p/%.o: $(1)/%.c $(LINK_PROTO_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $$(@D)
	$(Q)gcc $$(CORE_CFLAGS) -O1 -g $(SAN_FLAGS) -c $$< -o $$@
endef
$(foreach d,protocol/c $(BUILD)/gen/proto $(BUILD)/gen/lcm_c,$(eval $(call proto_obj_rules,$(d))))
$(PROTO_LIB): $(call proto_objs,opt)
	$(Q)rm -f $@.tmp && ar rcs $@.tmp $^ && mv $@.tmp $@
$(PROTO_SAN_LIB): $(call proto_objs,san)
	$(Q)rm -f $@ && ar rcs $@ $^
$(CORE_SO_FLOAT): $(call core_objs,pic,$(CORE_FLOAT) $(CORE_PROTO))
	$(Q)gcc -shared -o $@ $^ -lm
$(CORE_SO_FIXED): $(call core_objs,pic,$(CORE_FIXED) $(CORE_PROTO))
	$(Q)gcc -shared -o $@ $^ -lm

# cmocka unit tests, ASan/UBSan. test_<module> links the float build; the numeric modules
# (obs, app) are also linked against the fixed build as test_<module>_fixed.
CORE_TEST_DIR := tests/firmware/core
CORE_TEST_B := $(BUILD)/tests/firmware/core
CORE_TESTS := enc servo exc safety gains innov obs ctl app
CORE_TEST_BINS := $(patsubst %,$(CORE_TEST_B)/test_%,$(CORE_TESTS)) \
  $(CORE_TEST_B)/test_obs_fixed $(CORE_TEST_B)/test_app_fixed $(CORE_TEST_B)/test_link \
  $(CORE_TEST_B)/test_replay_store
CORE_TEST_CFLAGS = $(CORE_CFLAGS) -I$(CORE_TEST_DIR) -I$(BUILD)/gen -O1 -g $(SAN_FLAGS)
# the tests' rig (rig_fixture.h) is the rendered one
CORE_TEST_RIG := $(BUILD)/gen/rig_config.h

# the link and replay-store tests also need the codec (and the fixtures under tests/firmware/core)
$(CORE_TEST_B)/test_link $(CORE_TEST_B)/test_replay_store: $(CORE_TEST_B)/test_%: $(CORE_TEST_DIR)/test_%.c $(wildcard $(CORE_TEST_DIR)/*.h) $(CORE_TEST_RIG) $(CORE_SAN_FLOAT) $(PROTO_SAN_LIB) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_TEST_CFLAGS) $< $(CORE_SAN_FLOAT) $(PROTO_SAN_LIB) -lcmocka -lm -o $@

$(CORE_TEST_B)/test_%_fixed: $(CORE_TEST_DIR)/test_%.c $(wildcard $(CORE_TEST_DIR)/*.h) $(CORE_TEST_RIG) $(CORE_SAN_FIXED) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_TEST_CFLAGS) -DCORE_TEST_FIXED=1 $< $(CORE_SAN_FIXED) -lcmocka -lm -o $@

$(CORE_TEST_B)/test_%: $(CORE_TEST_DIR)/test_%.c $(wildcard $(CORE_TEST_DIR)/*.h) $(CORE_TEST_RIG) $(CORE_SAN_FLOAT) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_TEST_CFLAGS) $< $(CORE_SAN_FLOAT) -lcmocka -lm -o $@

CTESTS += $(CORE_TEST_BINS)
TEST_DEPS += $(CORE_SO_FLOAT) $(CORE_SO_FIXED) $(CORE_LIB_FLOAT) $(CORE_LIB_FIXED) $(PROTO_LIB)

core-test: $(CORE_TEST_BINS) $(CORE_SO_FLOAT) $(CORE_SO_FIXED) $(CORE_LIB_FLOAT) $(CORE_LIB_FIXED) ## run the core's C unit tests and its pytest (tests/firmware/core)
	$(Q)fail=0; for t in $(CORE_TEST_BINS); do echo "== $$t"; $$t || fail=1; done; \
	  $(PY) -m pytest -q tests/firmware/core || fail=1; exit $$fail

# Cortex-M4F compile check: every core source, both numeric builds, with stack usage.
ARM_CC := arm-none-eabi-gcc
ARM_CORE_FLAGS = $(CORE_CFLAGS) -mcpu=cortex-m4 -mthumb -mfloat-abi=hard \
  -mfpu=fpv4-sp-d16 -O2 -fstack-usage
ARM_B := $(BUILD)/arm/core
ARM_MODS := $(sort $(CORE_FLOAT) $(CORE_FIXED) $(CORE_PROTO) link replay_store)

$(ARM_B)/%.o: $(CORE_DIR)/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)$(ARM_CC) $(ARM_CORE_FLAGS) -c $< -o $@
$(ARM_B)/%.o: protocol/c/%.c $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)$(ARM_CC) $(ARM_CORE_FLAGS) -c $< -o $@

core-arm: $(patsubst %,$(ARM_B)/%.o,$(ARM_MODS)) ## compile the core for Cortex-M4F and list stack usage per function (build/arm/core/stack.txt)
	$(Q)cat $(ARM_B)/*.su | awk -F'\t' '{printf "%6d  %-8s %s\n", $$2, $$3, $$1}' | sort -rn > $(ARM_B)/stack.txt
	$(Q)echo "stack usage per function (bytes), largest first; full list: $(ARM_B)/stack.txt"; head -15 $(ARM_B)/stack.txt

# Rig and policy parameters from the model file and the policy table (aeroctl.rigcodegen):
# build/gen/rig_config.{h,txt}, the same for every board.
RIG_MODEL ?= gains/models/nata-1997.toml
RIG_GEN := $(BUILD)/gen/rig_config.h $(BUILD)/gen/rig_config.txt
.PHONY: rig-header
rig-header: $(RIG_GEN) ## render build/gen/rig_config.h and rig_config.txt from RIG_MODEL (default nata-1997) and RIG_POLICY
RIG_POLICY ?= gains/policy.toml
$(BUILD)/gen/rig_config.h: $(RIG_MODEL) $(RIG_POLICY) groundstation/aeroctl/rigcodegen.py groundstation/aeroctl/modelhash.py groundstation/aeroctl/policy.py | $(SETUP)
	$(Q)$(PY) -m aeroctl.rigcodegen $(RIG_MODEL) $(BUILD)/gen $(RIG_POLICY)
$(BUILD)/gen/rig_config.txt: $(BUILD)/gen/rig_config.h ;

# The firmware host build with the link on a pty: build/host/aeroctl-fw(-fixed). Objects of
# the host board are runner.mk's (read later, hence the literal paths); hostsim is hostsim.mk's.
FW_HOST := $(BUILD)/host/aeroctl-fw
FW_HOST_FIXED := $(BUILD)/host/aeroctl-fw-fixed
FW_HOST_OBJS := $(BUILD)/host/board/board_host.o $(BUILD)/host/board/host_glue.o $(BUILD)/host/board/board_storage.o $(BUILD)/host/board/board_rig.o $(BUILD)/host/board/board_tick.o \
  $(CORE_B)/fw/main_fw.o
FW_HOSTSIM_A := $(BUILD)/host/libhostsim.a
$(CORE_B)/fw/main_fw.o: firmware/board/host/main_fw.c firmware/board/host/board_host.h firmware/board/host/host_glue.h firmware/board/board_storage.h firmware/board/board_rig.h firmware/board/board_tick.h $(CORE_HDRS) $(CORE_GEN_STAMP) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_CFLAGS) -O2 -g -Ifirmware/board -Ifirmware/board/host -Ihostsim/include -c $< -o $@
$(FW_HOST): $(FW_HOST_OBJS) $(CORE_LIB_FLOAT) $(PROTO_LIB) $(FW_HOSTSIM_A)
	$(Q)g++ -o $@.tmp $^ -lm && mv $@.tmp $@
$(FW_HOST_FIXED): $(FW_HOST_OBJS) $(CORE_LIB_FIXED) $(PROTO_LIB) $(FW_HOSTSIM_A)
	$(Q)g++ -o $@.tmp $^ -lm && mv $@.tmp $@
.PHONY: fw-host
fw-host: $(FW_HOST) $(FW_HOST_FIXED) ## build the firmware host build with the link on a pty (build/host/aeroctl-fw, -fixed)
TEST_DEPS += $(FW_HOST) $(FW_HOST_FIXED) $(RIG_GEN)
