# Two commands for a fresh machine (see README.md):
#   make demo   set up .venv, install botlab, run the speed-run mission in the drive_maze arena (sim)
#   make test   run the test suite
VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin

.PHONY: demo test bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/botlab run missions/speed_run.yaml --out runs/demo

test: $(VENV)/.installed
	$(BIN)/python -m pytest

bench: $(VENV)/.installed
	$(BIN)/botlab bench sim
	$(BIN)/botlab bench runner
	$(BIN)/botlab bench slam
	$(BIN)/botlab bench planning
	$(BIN)/botlab bench vision

clean:
	rm -rf runs .pytest_cache
