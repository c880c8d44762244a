# Two commands for a fresh machine (see README.md):
#   make demo   set up .venv, install botlab, run the speed-run mission in the drive_maze arena (sim)
#   make test   run the test suite (first adding the `cluster` extra, Ray, for the Ray engine's test)
#   make wheel-check  build the wheel, install it alone in a fresh venv, run it from an empty folder
VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin

.PHONY: demo test wheel-check bench robustness clean

# The distribution was called `botlab` before 0.1.0 (its editable install still maps `hal`,
# `behaviors`, ... and registers `behaviors.builtin` a second time): removed from an old .venv.
$(VENV)/.installed: pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip uninstall --quiet --yes botlab 2>/dev/null || true
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@# numba's on-disk caches name the module they were compiled in (before 0.1.0: `sim2d...`,
	@# `plugins...`); a stale one fails to load under botlab.*. Compiled again on first use.
	find hal behaviors plugins sim2d -name '*.nbi' -o -name '*.nbc' | xargs rm -f
	touch $@

# The tests also cover `botlab compete --cluster` on a local Ray cluster: Ray (an 80 MB wheel)
# is installed for them, not for the demo.
$(VENV)/.cluster: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,cluster]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/botlab run missions/speed_run.yaml --out runs/demo

test: $(VENV)/.cluster
	$(BIN)/python -m pytest

wheel-check: $(VENV)/.installed
	PY=$(BIN)/python bash .ci/wheel_check

bench: $(VENV)/.installed
	$(BIN)/botlab bench sim
	$(BIN)/botlab bench runner
	$(BIN)/botlab bench slam
	$(BIN)/botlab bench planning
	$(BIN)/botlab bench vision

# The events across their whole space (tools/robustness_matrix.yaml) into docs/robustness.md.
# Hours on two cores; not part of CI. A cell already run is skipped (compete resumes).
robustness: $(VENV)/.installed
	$(BIN)/python tools/robustness.py run --tag after
	$(BIN)/python tools/robustness.py report --tag after --beside before --doc docs/robustness.md

clean:
	rm -rf runs .pytest_cache
