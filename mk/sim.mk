# `make sim`: the README's main command: the paper's showcase on the firmware host build.
.PHONY: sim
sim: $(SETUP) $(SIM_RUNNER) ## the main job: run the paper's showcase scenarios, print the table and where the files are
	$(Q)$(AEROCTL) showcase --out $(BUILD)/showcase
