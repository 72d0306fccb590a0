# Reliability: the link bad-input harness (short run in `make test`, long campaign in
# `make fuzz`) and the one-hour soak, through aeroctl-fw + bridge + logger in real time
# (`make soak`) or on the lockstep runner (`make soak-runner`). Fault scenarios live in
# tests/firmware/scenarios/ and run with pytest. Figures: RELIABILITY.md.

REL_B := $(BUILD)/reliability
FUZZ_LINK := $(REL_B)/fuzz_link
FUZZ_INPUTS ?= 100000
FUZZ_SEEDS ?= 1 2 3 4 5
SOAK_S ?= 3600

# ASan/UBSan build against the core's and the codec's sanitizer libs (firmware.mk).
$(FUZZ_LINK): tests/firmware/core/fuzz_link.c tests/firmware/core/wire_entry.h $(CORE_HDRS) $(BUILD)/gen/rig_config.h $(CORE_SAN_FLOAT) $(PROTO_SAN_LIB) | $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CORE_CFLAGS) -Itests/firmware/core -I$(BUILD)/gen -O1 -g $(SAN_FLAGS) $< $(CORE_SAN_FLOAT) $(PROTO_SAN_LIB) -lm -o $@.tmp && mv $@.tmp $@

TEST_DEPS += $(FUZZ_LINK)

.PHONY: fuzz-link soak soak-runner
fuzz-link: $(FUZZ_LINK) ## seeded link bad-input campaign: FUZZ_INPUTS (100000) per seed in FUZZ_SEEDS, figures in build/reliability/fuzz-*.json
	$(Q)fail=0; for s in $(FUZZ_SEEDS); do \
	  echo "== fuzz_link $(FUZZ_INPUTS) inputs, seed $$s"; \
	  $(FUZZ_LINK) $(FUZZ_INPUTS) $$s $(REL_B)/fuzz-$$s.json | grep -v '^rx_err' || fail=1; done; \
	  echo "== hil_sensor probe (F3)"; $(FUZZ_LINK) --hil-probe || fail=1; exit $$fail

soak: $(SETUP) $(BUILD)/host/aeroctl-fw ## one hour (SOAK_S, wall clock) at 20 m/s with gusts: aeroctl-fw + bridge + logger, no lost frame, bounded memory, estimator bound
	$(Q)$(PY) tools/soak.py --via link --duration $(SOAK_S) --out $(REL_B)/soak-link

soak-runner: $(SETUP) $(BUILD)/host/aeroctl-sim ## the same simulated hour (SOAK_S) on the lockstep runner (about 20 s): tick continuity, memory, estimator bound
	$(Q)$(PY) tools/soak.py --via runner --duration $(SOAK_S) --out $(REL_B)/soak
