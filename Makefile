# The two commands of the README: `make demo` (main job) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench fmus clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

fmus: $(STAMP)
	$(BIN)/python build_fmus.py

demo: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m cosim run systems/testbed_physical_lqr.ssd --stop-time 50 --step 0.1 --out out/testbed_physical_lqr.csv --plot out/testbed_physical_lqr.png

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m benchmarks

clean:
	rm -rf fmus out build
