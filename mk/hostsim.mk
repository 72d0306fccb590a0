# hostsim: the plant simulator (C API in hostsim/include/plant.h, C++17 + Eigen + toml++ inside).
# Binaries are linked to a temporary name and renamed, so a concurrent test run never loads a
# half-written file. Optimised shared/static libraries for the runner and Python, and an ASan/UBSan build for the
# C API test.

HOSTSIM_DIR := $(BUILD)/host
HOSTSIM_SRCS := $(wildcard hostsim/src/*.cpp)
HOSTSIM_OBJS := $(patsubst hostsim/src/%.cpp,$(HOSTSIM_DIR)/obj/%.o,$(HOSTSIM_SRCS))
HOSTSIM_SAN_OBJS := $(patsubst hostsim/src/%.cpp,$(HOSTSIM_DIR)/san/obj/%.o,$(HOSTSIM_SRCS))
HOSTSIM_SO := $(HOSTSIM_DIR)/libhostsim.so
HOSTSIM_A := $(HOSTSIM_DIR)/libhostsim.a
HOSTSIM_SAN_A := $(HOSTSIM_DIR)/san/libhostsim.a
HOSTSIM_CTEST := $(HOSTSIM_DIR)/san/test_plant_capi
# relative to the repository root, where make runs the test (no absolute path in the binary)
HOSTSIM_MODEL := gains/models/nata-1997.toml

# -ffp-contract=off as everywhere on the host, so results do not depend on FMA contraction.
HOSTSIM_CXXFLAGS := -std=c++17 -Wall -Wextra -Werror -ffp-contract=off -fPIC \
  -Ihostsim/include -isystem /usr/include/eigen3 -MMD -MP

.PHONY: hostsim hostsim-test
hostsim: $(HOSTSIM_SO) $(HOSTSIM_A) ## build the plant simulator (build/host/libhostsim.{so,a})

hostsim-test: $(HOSTSIM_CTEST) $(HOSTSIM_SO) ## run the hostsim C API test (ASan/UBSan) and its pytest
	$(Q)$(HOSTSIM_CTEST)
	$(Q)$(PY) -m pytest -q tests/hostsim

$(HOSTSIM_DIR)/obj/%.o: hostsim/src/%.cpp | $(SETUP)
	@mkdir -p $(@D)
	$(Q)g++ $(HOSTSIM_CXXFLAGS) -O3 -c $< -o $@

$(HOSTSIM_DIR)/san/obj/%.o: hostsim/src/%.cpp | $(SETUP)
	@mkdir -p $(@D)
	$(Q)g++ $(HOSTSIM_CXXFLAGS) -O1 -g $(SAN_FLAGS) -c $< -o $@

$(HOSTSIM_SO): $(HOSTSIM_OBJS)
	$(Q)g++ -shared -o $@.tmp $^ && mv -f $@.tmp $@

$(HOSTSIM_A): $(HOSTSIM_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(HOSTSIM_SAN_A): $(HOSTSIM_SAN_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(HOSTSIM_CTEST): tests/hostsim/test_plant_capi.c hostsim/include/plant.h $(HOSTSIM_SAN_A) $(SETUP)
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O1 -g $(SAN_FLAGS) -Ihostsim/include \
	  -DHOSTSIM_MODEL_PATH='"$(HOSTSIM_MODEL)"' -c $< -o $@.o
	$(Q)g++ $(SAN_FLAGS) -o $@.tmp $@.o $(HOSTSIM_SAN_A) -lcmocka -lm && mv -f $@.tmp $@

-include $(HOSTSIM_OBJS:.o=.d) $(HOSTSIM_SAN_OBJS:.o=.d)

CTESTS += $(HOSTSIM_CTEST)
TEST_DEPS += $(HOSTSIM_SO)
