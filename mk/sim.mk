# `make sim`: the README's main command. Until hostsim lands it runs the flutter analysis.
.PHONY: sim
sim: flutter ## the main job: run the showcase and print where its files are
