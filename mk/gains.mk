# Gain sets: C header of the default schedule for the firmware (stdlib-only codegen), and the
# C test that compiles generated headers against firmware/core/gains.h and runs the firmware's
# own validation (digests, set hash, Q copies, stability) on them.

GAINS_DEFAULT_SET := gains/sets/schedule-servo-1-37.toml
GAINS_PAPER_SET := gains/sets/paper-19p06.toml
GAINS_GEN := $(BUILD)/gen
GAINS_CODEGEN_SRC := groundstation/aeroctl/codegen.py groundstation/aeroctl/gainset.py
GAINS_TEST_B := $(BUILD)/tests/gains
GAINS_TEST_BIN := $(GAINS_TEST_B)/test_gains_header

.PHONY: gains-header gains-test
gains-header: $(GAINS_GEN)/gains_default.h ## render the default gain schedule to build/gen/gains_default.h

$(GAINS_GEN)/gains_default.h: $(GAINS_DEFAULT_SET) $(GAINS_CODEGEN_SRC) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)$(PY) -m aeroctl.codegen $< $@ gains_default

$(GAINS_GEN)/gains_paper.h: $(GAINS_PAPER_SET) $(GAINS_CODEGEN_SRC) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)$(PY) -m aeroctl.codegen $< $@ gains_paper

$(GAINS_TEST_BIN): tests/gains/test_gains_header.c $(GAINS_GEN)/gains_default.h $(GAINS_GEN)/gains_paper.h firmware/core/gains.c firmware/core/gains.h protocol/c/sha256.c | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O1 -g $(SAN_FLAGS) -Ifirmware/core -Iprotocol/c -I$(GAINS_GEN) $< firmware/core/gains.c protocol/c/sha256.c -lcmocka -lm -o $@

CTESTS += $(GAINS_TEST_BIN)

gains-test: $(GAINS_TEST_BIN) $(SETUP) ## run the design/gain-set tests (C header check, then tests/gains and the design tool's tests)
	$(Q)$(GAINS_TEST_BIN) && $(PY) -m pytest -q tests/gains tests/groundstation/test_design_lqr_kalman.py tests/groundstation/test_gainset_file.py tests/groundstation/test_codegen_header.py

# The committed gain sets, verified once (aeroctl.setcheck: stability recomputed over every
# stated interval); the result is cached under build/cache/setcheck so the ops verbs and the
# tests that upload these sets do not pay the recomputation each time.
SETCHECK_STAMP := $(BUILD)/cache/setcheck/.committed.stamp
$(SETCHECK_STAMP): $(wildcard gains/sets/*.toml) $(wildcard gains/models/*.toml) groundstation/aeroctl/setcheck.py | $(SETUP)
	$(Q)$(PY) -m aeroctl.setcheck $(wildcard gains/sets/*.toml)
	$(Q)mkdir -p $(@D) && touch $@
TEST_DEPS += $(SETCHECK_STAMP)
