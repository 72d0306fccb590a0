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

# Flags shared by every build of the firmware core and by host C code (issue: identical
# arithmetic on every build: GCC fuses a*x+y on Cortex-M4F but not on x86-64).
CSTD_FLAGS := -std=c11 -Wall -Wextra -Werror -ffp-contract=off
SAN_FLAGS := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
# Site-packages of the venv: the lcm wheel ships lcm-gen, liblcm and its headers there.
VENV_SITE = $(shell $(PY) -c 'import sysconfig;print(sysconfig.get_paths()["purelib"])' 2>/dev/null)
LCM_INC = $(VENV_SITE)/include
LCM_LIB = $(VENV_SITE)/lib

# Fragments append to these: C test binaries run by `make test` (each prints its
# "N passed, N failed" line and exits non-zero on failure), and other things pytest needs.
CTESTS :=
TEST_DEPS :=

.PHONY: help setup test sim clean flutter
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

include $(sort $(wildcard mk/*.mk))

test: $(SETUP) $(CTESTS) $(TEST_DEPS) ## run every test: C unit tests, then pytest
	$(Q)fail=0; for t in $(CTESTS); do echo "== $$t"; $$t || fail=1; done; \
	  $(PY) -m pytest -q tests || fail=1; exit $$fail

clean: ## remove build/ (keeps .venv)
	$(Q)rm -rf $(BUILD)
