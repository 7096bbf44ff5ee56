# The two commands of the README: `make demo` (main job) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench fmus systems clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

fmus: $(STAMP)
	$(BIN)/python build_fmus.py

demo: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m experiments --out out --fmus fmus

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m benchmarks

systems: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m experiments.systems

clean:
	rm -rf fmus out build
