# papilio: two commands on a fresh machine.
#   make demo  - set up .venv, install papilio, run experiment 1 (runs/demo)
#   make test  - set up .venv, install papilio with the dev extras, run the tests
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test bench install clean viewer

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# pip always rebuilds a local project, so the compiled plugin follows the source
install: $(BIN)/python
	$(BIN)/python -m pip install --quiet ".[dev]"

demo: install
	$(BIN)/papilio fly --out runs/demo --overwrite
	$(BIN)/papilio model --out runs/demo/butterfly.xml
	$(BIN)/papilio render runs/demo --out runs/demo/flight.mp4
	$(BIN)/papilio export runs/demo --out runs/demo/flight.glb
	$(BIN)/papilio stability
	@echo "experiment 1 is in runs/demo (summary.json, trajectory.npz, *.png, flight.mp4, flight.glb);"
	@echo "open the model with: $(BIN)/python -m mujoco.viewer --mjcf runs/demo/butterfly.xml"
	@echo "watch it in a browser: $(BIN)/papilio view runs/demo --open"

# the web viewer's sources and the Node tools the tests run (npm, pinned by the lockfile)
web/node_modules: web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund
	touch web/node_modules

# rebuild the viewer bundle that the Python package ships (src/papilio/viewer_page)
viewer: web/node_modules
	cd web && node build.mjs

test: install web/node_modules
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/flight_speed.py
	$(BIN)/python benchmarks/generation_speed.py

clean:
	rm -rf build runs .pytest_cache
