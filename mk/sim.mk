# `make sim`: the README's main command: the paper's showcase on the firmware host build.
.PHONY: sim
sim: $(SETUP) $(SIM_RUNNER) ## the main job: run the paper's showcase scenarios, print the table and where the files are
	$(Q)$(AEROCTL) showcase --out $(BUILD)/showcase

.PHONY: sim-qemu
sim-qemu: $(SETUP) firmware plant-server ## the STM32F4 ELF in QEMU against the plant server: paper gains, 16 m/s, 5 mm release
	$(Q)$(AEROCTL) sim --target qemu --gains gains/sets/paper-19p06.toml --speed 16 --ic h=0.005 \
	  --duration 5 --out $(BUILD)/sim-qemu
