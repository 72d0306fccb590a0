# aeroctl top-level Makefile. Every target is phony and listed by `make help`; all output goes
# under build/. Component rules live in mk/*.mk (one fragment per part, included below).
# V=1 shows the full commands.

.DEFAULT_GOAL := help
SHELL := /bin/bash
BUILD := build
PY := .venv/bin/python
AEROCTL := .venv/bin/aeroctl
SETUP := $(BUILD)/.setup.stamp
ifeq ($(V),1)
Q :=
else
Q := @
endif

# Flags shared by every build of the firmware core and by host C code (identical
# arithmetic on every build: GCC fuses a*x+y on Cortex-M4F but not on x86-64).
CSTD_FLAGS := -std=c11 -Wall -Wextra -Werror -ffp-contract=off
SAN_FLAGS := -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -fno-omit-frame-pointer
# The float build's multiply-accumulates are explicit fmaf() calls (obs_float.c): one instruction
# on the Cortex-M4F and, with -mfma, on an x86-64 host that has FMA (every x86-64 CPU since 2013
# and the CI machine); without it GCC calls libm's fmaf per term (the same bits, several times
# slower). Host builds of the core add HOST_FMA_FLAGS; it is empty on a CPU without FMA and on
# other architectures (AArch64 has the instruction without a flag).
HOST_FMA_FLAGS := $(if $(and $(filter x86_64,$(shell uname -m)),$(shell grep -qw fma /proc/cpuinfo 2>/dev/null && echo y)),-mfma)
# Site-packages of the venv: the lcm wheel ships lcm-gen, liblcm and its headers there.
VENV_SITE = $(shell $(PY) -c 'import sysconfig;print(sysconfig.get_paths()["purelib"])' 2>/dev/null)
LCM_INC = $(VENV_SITE)/include
LCM_LIB = $(VENV_SITE)/lib

# Fragments append to these: C test binaries run by `make test` (each prints its
# "N passed, N failed" line and exits non-zero on failure), and other things pytest needs.
CTESTS :=
TEST_DEPS :=

.PHONY: help setup test test-unit test-c sim clean flutter
help: ## list the targets
	@grep -hE '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | sort -u | \
	  awk 'BEGIN{FS=":.*## "}{printf "  %-18s %s\n", $$1, $$2}'

setup: ## install Debian packages and the Python venv (.venv); idempotent and fast
	$(Q)tools/setup.sh
	$(Q)mkdir -p $(BUILD) && touch $(SETUP)

$(SETUP): tools/setup.sh groundstation/pyproject.toml
	$(Q)tools/setup.sh
	$(Q)mkdir -p $(BUILD) && touch $@

flutter: $(SETUP) ## open-loop flutter analysis of the default rig model (PNG under build/flutter/)
	$(Q)$(AEROCTL) flutter --out $(BUILD)/flutter

# protocol.mk first: the others name its PROTO_* files as prerequisites, which make expands
# when it reads a rule (fuzz.mk, read before it alphabetically, had an empty PROTO_GEN_STAMP, so
# `make fuzz` in a fresh clone compiled before the LCM C was generated).
include mk/protocol.mk
include $(filter-out mk/protocol.mk,$(sort $(wildcard mk/*.mk)))

# A change of how things are compiled rebuilds what it compiled. Make compares only file times,
# so an object built with other flags (a flag edited in a fragment, a variable given on the
# command line, another compiler) was kept and linked as if current. BUILD_FLAGS_STAMP holds
# the compilers' versions, the shared flag variables and a digest of the make files' lines
# (comments left out); it is rewritten, when make reads this file, only if that text changed.
# Every target has it as an extra prerequisite (.EXTRA_PREREQS: not in $^, so no command line
# changes; GNU make 4.3 honours it globally or per target, not per pattern), but the venv set-up.
BUILD_FLAGS_STAMP := $(BUILD)/.build-flags
BUILD_FLAGS := $(shell gcc -dumpfullversion 2>/dev/null; arm-none-eabi-gcc -dumpfullversion 2>/dev/null; \
  clang -dumpversion 2>/dev/null; cat Makefile $(sort $(wildcard mk/*.mk)) | grep -v '^[[:space:]]*\#' | sha256sum) \
  | $(CSTD_FLAGS) | $(SAN_FLAGS) | $(HOST_FMA_FLAGS) | $(CFLAGS) | $(CXXFLAGS) | $(LDFLAGS)
ifneq ($(file <$(BUILD_FLAGS_STAMP)),$(BUILD_FLAGS))
$(shell mkdir -p $(BUILD))
$(file >$(BUILD_FLAGS_STAMP),$(BUILD_FLAGS))
endif
.EXTRA_PREREQS := $(BUILD_FLAGS_STAMP)
$(SETUP): .EXTRA_PREREQS :=

# Tiers (pytest markers in pytest.ini): `test` runs everything; `test-unit` the C unit tests and
# the Python tests marked neither realtime, qemu nor slow (under a minute once built).
UNIT_MARKERS := not realtime and not qemu and not slow
run_ctests = fail=0; for t in $(1); do echo "== $$t"; $$t || fail=1; done

test: $(SETUP) $(CTESTS) $(TEST_DEPS) ## run every test: C unit tests, then pytest (all tiers)
	$(Q)$(call run_ctests,$(CTESTS)); $(PY) -m pytest -q tests || fail=1; exit $$fail

test-unit: $(SETUP) $(CTESTS) $(TEST_DEPS) ## the fast tier: C unit tests, then pytest -m "not realtime and not qemu and not slow"
	$(Q)$(call run_ctests,$(CTESTS)); $(PY) -m pytest -q -m "$(UNIT_MARKERS)" tests || fail=1; exit $$fail

# make test-c FILES=...: the C tests built from the named sources (test_x.c builds test_x and,
# for the numeric modules, test_x_fixed) or from every test_*.c under a named folder.
TEST_C_SRCS = $(foreach f,$(FILES),$(if $(filter %.c,$(f)),$(f),$(shell find $(f) -name 'test_*.c' 2>/dev/null)))
TEST_C_BINS = $(strip $(foreach s,$(TEST_C_SRCS),$(filter %/$(basename $(notdir $(s))) %/$(basename $(notdir $(s)))_fixed,$(CTESTS))))
test-c: $(SETUP) $(TEST_C_BINS) ## build and run the C tests of FILES (sources or folders): make test-c FILES=tests/firmware/core/test_enc.c
	$(Q)if [ -z "$(FILES)" ]; then echo "test-c: name the tests: make test-c FILES='tests/firmware/core/test_enc.c ...' (test sources or folders)" >&2; exit 2; fi
	$(Q)if [ -z "$(TEST_C_BINS)" ]; then echo "test-c: no C test is built from '$(FILES)' (C tests: $(notdir $(CTESTS)))" >&2; exit 2; fi
	$(Q)$(call run_ctests,$(TEST_C_BINS)); exit $$fail

clean: ## remove build/ (keeps .venv)
	$(Q)rm -rf $(BUILD)
