# Wire protocol: LCM code generation, the C frame codec (protocol/c/: COBS, CRC-32C, framing,
# HMAC, SHA-256, SipHash), its tests, the arm-none-eabi no-malloc link probe and the libFuzzer harness.
# Output under build/. The protocol depends on nothing else of the repository: the channel
# table is rendered by protocol/gen_channels.py (standard library only).
#
# For other parts that compile the codec into firmware or host programs:
#   $(PROTO_GEN_STAMP)  prerequisite: generated LCM C and channel table are up to date
#   $(PROTO_CFLAGS)     include paths (protocol/c, generated LCM C, channel table, lcm_coretypes.h)
#   $(PROTO_SRCS)       every C source of the codec (protocol/c + generated)

PROTO_GEN_C := $(BUILD)/gen/lcm_c
PROTO_GEN_PY := $(BUILD)/gen/lcm_py
PROTO_GEN_CH := $(BUILD)/gen/proto
PROTO_LCM := $(sort $(wildcard protocol/*.lcm))
PROTO_TYPES := $(basename $(notdir $(PROTO_LCM)))
PROTO_GEN_STAMP := $(PROTO_GEN_C)/.stamp $(PROTO_GEN_CH)/proto_channels.h
LCM_GEN := .venv/bin/lcm-gen
PROTO_C := protocol/c
PROTO_CORE_SRCS := $(addprefix $(PROTO_C)/,sha256.c hmac_sha256.c siphash.c proto_crc.c proto_cobs.c \
                   proto_frame.c proto_gain.c)
PROTO_SRCS := $(PROTO_CORE_SRCS) $(PROTO_GEN_CH)/proto_channels.c \
              $(patsubst %,$(PROTO_GEN_C)/aeroctl_msgs_%.c,$(PROTO_TYPES))
PROTO_CFLAGS = -I$(PROTO_C) -I$(PROTO_GEN_C) -I$(PROTO_GEN_CH) -I$(LCM_INC)
PROTO_HDRS := $(wildcard $(PROTO_C)/*.h)
PROTO_OUT := $(BUILD)/protocol

ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
FUZZ_SECONDS ?= 60

.PHONY: proto-gen proto-tests proto-arm fuzz-proto

proto-gen: $(PROTO_GEN_STAMP) $(PROTO_GEN_PY)/.sources.sha256 ## generate LCM C/Python and the C channel table under build/gen/

# Each lcm-gen run writes into a fresh folder that is swapped in, so readers never see half.
$(PROTO_GEN_C)/.stamp: $(PROTO_LCM) $(SETUP)
	$(Q)rm -rf $(PROTO_GEN_C).tmp && mkdir -p $(PROTO_GEN_C).tmp
	$(Q)$(LCM_GEN) -c --c-no-pubsub --c-cpath $(PROTO_GEN_C).tmp --c-hpath $(PROTO_GEN_C).tmp $(PROTO_LCM)
	$(Q)touch $(PROTO_GEN_C).tmp/.stamp && rm -rf $(PROTO_GEN_C) && mv $(PROTO_GEN_C).tmp $(PROTO_GEN_C)

# Only the files lcm-gen writes (a catch-all %.c rule let make "build" X.d.c when it tried to
# remake the F4 build's included X.d dependency files after a .lcm change, and the compile failed).
$(patsubst %,$(PROTO_GEN_C)/aeroctl_msgs_%.c,$(PROTO_TYPES)): $(PROTO_GEN_C)/.stamp ;

$(PROTO_GEN_PY)/.sources.sha256: $(PROTO_LCM) $(SETUP)
	$(Q)$(PY) -c 'from aeroctl.link.lcmgen import ensure_lcm_py; ensure_lcm_py()'

$(PROTO_GEN_CH)/proto_channels.h: protocol/channels.toml $(PROTO_LCM) protocol/gen_channels.py $(SETUP)
	$(Q)$(PY) protocol/gen_channels.py $(PROTO_GEN_CH)
	$(Q)touch $@
$(PROTO_GEN_CH)/proto_channels.c: $(PROTO_GEN_CH)/proto_channels.h ;

# Host builds under ASan/UBSan: one rule per program, sources compiled together (small).
PROTO_HOST_CC := gcc $(CSTD_FLAGS) $(SAN_FLAGS) -g -O1
PROTO_CTESTS := $(PROTO_OUT)/test_proto_crypto $(PROTO_OUT)/test_proto_frame
PROTO_DEPS := $(PROTO_GEN_STAMP) $(PROTO_CORE_SRCS) $(PROTO_HDRS)

$(PROTO_OUT)/test_proto_crypto: tests/protocol/test_proto_crypto.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)$(PROTO_HOST_CC) $(PROTO_CFLAGS) -o $@ $< $(PROTO_C)/sha256.c $(PROTO_C)/hmac_sha256.c $(PROTO_C)/siphash.c -lcmocka

$(PROTO_OUT)/test_proto_frame: tests/protocol/test_proto_frame.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)$(PROTO_HOST_CC) $(PROTO_CFLAGS) -o $@ $< $(PROTO_SRCS) -lcmocka

$(PROTO_OUT)/proto_tool: tests/protocol/proto_tool.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)$(PROTO_HOST_CC) $(PROTO_CFLAGS) -o $@ $< $(PROTO_SRCS)

proto-tests: $(PROTO_CTESTS) $(PROTO_OUT)/proto_tool ## build the protocol's C tests and its pytest driver (ASan/UBSan)

# arm-none-eabi link probe: the codec must link without any allocator (tests/protocol/test_arm_nomalloc.py).
PROTO_ARM_CC := arm-none-eabi-gcc $(ARM_FLAGS) $(CSTD_FLAGS) -Os -ffunction-sections -fdata-sections
PROTO_ARM_LD := --specs=nano.specs --specs=nosys.specs -nostartfiles -Wl,--gc-sections -Wl,-e,proto_arm_entry

$(PROTO_OUT)/arm/proto_nomalloc.elf: tests/protocol/arm_nomalloc.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)$(PROTO_ARM_CC) $(PROTO_CFLAGS) -o $@ $< $(PROTO_SRCS) $(PROTO_ARM_LD) -Wl,-Map,$(@:.elf=.map)

$(PROTO_OUT)/arm/proto_withcopy.elf: tests/protocol/arm_nomalloc.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)$(PROTO_ARM_CC) -DPROBE_COPY $(PROTO_CFLAGS) -o $@ $< $(PROTO_SRCS) $(PROTO_ARM_LD) -Wl,-Map,$(@:.elf=.map)

proto-arm: $(PROTO_OUT)/arm/proto_nomalloc.elf $(PROTO_OUT)/arm/proto_withcopy.elf ## link the codec for Cortex-M4 (no-malloc probe + negative control)

# libFuzzer (clang): decoder + dispatcher. FUZZ_SECONDS=600 make fuzz-proto for a long run.
$(PROTO_OUT)/fuzz_proto: tests/protocol/fuzz/fuzz_proto.c $(PROTO_DEPS)
	$(Q)mkdir -p $(@D)
	$(Q)clang $(CSTD_FLAGS) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	  $(PROTO_CFLAGS) -o $@ $< $(PROTO_SRCS)

fuzz-proto: $(PROTO_OUT)/fuzz_proto ## fuzz the frame decoder+dispatcher for FUZZ_SECONDS (default 60) with libFuzzer
	$(Q)mkdir -p $(PROTO_OUT)/fuzz_corpus
	$(Q)cd $(PROTO_OUT) && ./fuzz_proto -max_total_time=$(FUZZ_SECONDS) -max_len=4096 \
	  -print_final_stats=1 fuzz_corpus $(CURDIR)/tests/protocol/fuzz/corpus

CTESTS += $(PROTO_CTESTS)
TEST_DEPS += $(PROTO_OUT)/proto_tool $(PROTO_OUT)/arm/proto_nomalloc.elf \
             $(PROTO_OUT)/arm/proto_withcopy.elf $(PROTO_GEN_PY)/.sources.sha256
