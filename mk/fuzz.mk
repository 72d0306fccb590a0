# Coverage-guided fuzzing of the whole rig firmware: tests/firmware/fuzz/fuzz_rig.c
# (link + app + gains + safety + replay store; signed inputs with a test key, gain
# upload/commit/save/load, reboots, flash corruption, power cuts, moving encoders) under libFuzzer
# with ASan, UBSan and float-cast-overflow, float and fixed builds. `make fuzz` runs each build
# for FUZZ_SECONDS (one core, nice 19), then replays the corpus through a coverage build and
# writes build/fuzz/report.json (executions, edges, crashes, line coverage per file; fails when a
# build crashed or link.c, gains.c, app.c or safety.c are below FUZZ_MIN_LINES %).
# The seeded bad-input campaign is `make fuzz-link`.

FUZZ_B := $(BUILD)/fuzz
FUZZ_MIN_LINES ?= 90
FUZZ_CORE_MODS := app ctl enc exc gains innov obs safety servo link replay_store
FUZZ_CORE_SRCS = $(patsubst %,firmware/core/%.c,$(FUZZ_CORE_MODS))
FUZZ_CFLAGS = $(CSTD_FLAGS) -g -O1 -Ifirmware/core -Itests/firmware/core -I$(BUILD)/gen $(PROTO_CFLAGS)
FUZZ_SAN := -fsanitize=fuzzer,address,undefined,float-cast-overflow -fno-sanitize-recover=all
FUZZ_COV := -fsanitize=fuzzer -fprofile-instr-generate -fcoverage-mapping
FUZZ_DEPS = tests/firmware/fuzz/fuzz_rig.c tests/firmware/core/wire_entry.h $(FUZZ_CORE_SRCS) $(wildcard firmware/core/*.h) $(PROTO_SRCS) $(PROTO_GEN_STAMP) $(BUILD)/gen/rig_config.h

$(FUZZ_B)/fuzz_rig_float $(FUZZ_B)/cov_rig_float: NUM_SRCS = firmware/core/obs_float.c firmware/core/ctl_float.c
$(FUZZ_B)/fuzz_rig_fixed $(FUZZ_B)/cov_rig_fixed: NUM_SRCS = firmware/core/obs_fixed.c firmware/core/ctl_fixed.c
$(FUZZ_B)/fuzz_rig_%: $(FUZZ_DEPS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)clang $(FUZZ_CFLAGS) $(FUZZ_SAN) tests/firmware/fuzz/fuzz_rig.c $(FUZZ_CORE_SRCS) $(NUM_SRCS) $(PROTO_SRCS) -lm -o $@.tmp && mv $@.tmp $@
$(FUZZ_B)/cov_rig_%: $(FUZZ_DEPS) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)clang $(FUZZ_CFLAGS) $(FUZZ_COV) tests/firmware/fuzz/fuzz_rig.c $(FUZZ_CORE_SRCS) $(NUM_SRCS) $(PROTO_SRCS) -lm -o $@.tmp && mv $@.tmp $@

FUZZ_BINS := $(FUZZ_B)/fuzz_rig_float $(FUZZ_B)/fuzz_rig_fixed $(FUZZ_B)/cov_rig_float $(FUZZ_B)/cov_rig_fixed
TEST_DEPS += $(FUZZ_B)/fuzz_rig_float $(FUZZ_B)/fuzz_rig_fixed

.PHONY: fuzz fuzz-build
fuzz-build: $(FUZZ_BINS) ## build the libFuzzer targets (float, fixed) and their coverage builds
fuzz: $(FUZZ_BINS) ## libFuzzer on the whole firmware, FUZZ_SECONDS (60) per build: executions, edges, crashes, line coverage per file (build/fuzz/report.json)
	$(Q)$(PY) tools/fuzz_report.py --build $(FUZZ_B) --seconds $(FUZZ_SECONDS) --min-lines $(FUZZ_MIN_LINES) \
	  --seeds tests/firmware/fuzz/rig_corpus
