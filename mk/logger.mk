# The logger's C receiver of LCM's udpm transport (groundstation/csrc/logrx.c, loaded by
# aeroctl.ops.logrx through ctypes; libc and pthreads only). `make setup` builds it, and so do
# the test and bench targets; without it `aeroctl log` receives through lcm-python (one line says so).
LOGRX_SO := $(BUILD)/host/liblogrx.so
$(LOGRX_SO): groundstation/csrc/logrx.c
	@mkdir -p $(@D)
	$(Q)gcc $(CSTD_FLAGS) -O2 -g -fPIC -shared $< -o $@.tmp -lpthread && mv -f $@.tmp $@

.PHONY: logrx
logrx: $(LOGRX_SO) ## build the logger's C receiver (build/host/liblogrx.so)
setup bench bench-quick soak: $(LOGRX_SO)
TEST_DEPS += $(LOGRX_SO)
