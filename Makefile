# The two commands a user needs: `make demo` and `make test`.  Both create or
# update .venv from pyproject.toml and build the FMUs first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SOURCES := $(shell find components -name '*.py' -o -name '*.c' -o -name '*.h' | grep -v __pycache__)

.PHONY: all venv fmus demo study sweeps sweep-gamma sweep-robust test lint bench bench-sweep clean

all: demo

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# cmake: fmpy's source-FMU build, which tests/test_native_sources.py runs on every native FMU
fmus/.built: $(STAMP) $(SOURCES)
	command -v cmake >/dev/null || (apt-get update -q && apt-get install -y -q cmake)
	$(BIN)/slfm build
	touch $@

fmus: fmus/.built

demo: fmus
	$(BIN)/slfm demo

study: fmus
	$(BIN)/slfm study

# The sweep studies (docs/sweeps.md): results/sweeps/<name>/{table.csv,summary.md,*.png}.
# WORKERS=N sets the local pool (default: all cores); an interrupted study resumes.
SWEEP_ARGS := $(if $(WORKERS),--workers $(WORKERS),)
sweep-gamma: fmus
	$(BIN)/slfm sweep scenarios/sweeps/gamma_pfd.toml $(SWEEP_ARGS)

sweep-robust: fmus
	$(BIN)/slfm sweep scenarios/sweeps/robust_soft.toml $(SWEEP_ARGS)
	$(BIN)/slfm sweep scenarios/sweeps/robust_stiff.toml $(SWEEP_ARGS)

sweeps: sweep-gamma sweep-robust

test: fmus
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check components orchestrator tests benchmarks

bench: fmus
	$(BIN)/python benchmarks/paper_speed.py
	$(BIN)/python benchmarks/master_overhead.py
	$(BIN)/python benchmarks/block_steps.py
	$(BIN)/python benchmarks/plant_step.py
	$(BIN)/python benchmarks/fmi3_speed.py

bench-sweep: fmus
	$(BIN)/python benchmarks/sweep_reuse.py
	$(BIN)/python benchmarks/sweep_throughput.py

clean:
	rm -rf fmus/*.fmu fmus/native fmus/native3 fmus/.built results build *.egg-info
