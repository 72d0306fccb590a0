# Lint and format: one .clang-format style for C/C++, ruff (ruff.toml) for Python.
# `make lint` runs `ruff check` on every Python file of the tree (pyflakes, pycodestyle) and the
# formatters' checks on FORMATTED, every source folder: a file out of style fails it, and
# `make format` puts it back in style.

RUFF := .venv/bin/ruff
CLANG_FORMAT := clang-format
FORMATTED := firmware hostsim groundstation protocol tests tools bench
FORMATTED_PY = $(filter %.py,$(shell git ls-files -- $(FORMATTED)))
FORMATTED_C = $(filter %.c %.h %.cpp %.hpp,$(shell git ls-files -- $(FORMATTED)))

.PHONY: lint format
lint: $(SETUP) ## ruff check on every Python file, clang-format and ruff format checks on the formatted paths (mk/lint.mk)
	$(Q)$(RUFF) check --quiet .
	$(Q)$(RUFF) format --quiet --check $(FORMATTED_PY)
	$(Q)$(if $(FORMATTED_C),$(CLANG_FORMAT) --dry-run -Werror $(FORMATTED_C))
	$(Q)echo "lint: ok (ruff check: whole tree; formatters: $(FORMATTED))"

format: $(SETUP) ## format the formatted paths in place (clang-format, ruff format) and apply ruff's safe fixes
	$(Q)$(RUFF) check --quiet --fix .
	$(Q)$(RUFF) format --quiet $(FORMATTED_PY)
	$(Q)$(if $(FORMATTED_C),$(CLANG_FORMAT) -i $(FORMATTED_C))
