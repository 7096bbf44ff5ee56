# The two commands of the README: `make demo` (main job) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The main job runs on the native (C) FMUs when a C compiler built them: the tables
# are the same in every flavour (tests/test_native_systems.py), the run much faster.
DEMO_FMUS := $(if $(shell command -v cc 2>/dev/null || command -v gcc 2>/dev/null),fmus/native,fmus)

.PHONY: demo test bench fmus systems dist clean repro-check

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

fmus: $(STAMP)
	$(BIN)/python build_fmus.py

demo:
	@start=$$(date +%s); \
	$(MAKE) --no-print-directory $(STAMP) || exit 1; \
	env_done=$$(date +%s); \
	$(BIN)/python build_fmus.py || exit 1; \
	build_done=$$(date +%s); \
	$(BIN)/python -m experiments --out report --fmus $(DEMO_FMUS) || exit 1; \
	end=$$(date +%s); \
	echo "timings: environment $$((env_done - start)) s, FMUs $$((build_done - env_done)) s," \
	     "experiments and report $$((end - build_done)) s, total $$((end - start)) s"

test: $(STAMP)
	$(BIN)/python -m pytest -q

# every benchmark, the master benchmark, then the four speed goals of issue 18 side by side
# (goal / measured / met: benchmarks/goals.py, on the master benchmark just run)
bench: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m benchmarks
	$(BIN)/python -m masterbench --out out/masterbench
	$(BIN)/python -m benchmarks.goals --masterbench out/masterbench

systems: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m experiments.systems

# The release bundle: every FMU of every flavour and platform, an SSP per shipped system,
# the master benchmark's cases, README, license, checksums: dist/quadrotor-fmus-<version>.zip
dist: $(STAMP)
	$(BIN)/python build_fmus.py
	$(BIN)/python -m release --out dist

# The same numbers under two BLAS kernels (issue 19, docs/reproducibility.md): the whole
# identification, the native FMUs and the main job under the default kernel and under
# OPENBLAS_CORETYPE=Prescott, compared (about 10 minutes on 2 cores)
repro-check: $(STAMP)
	$(BIN)/python -m experiments.repro_check --out out/repro

clean:
	rm -rf fmus out build dist
