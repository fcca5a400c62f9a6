# The two commands a user needs: `make demo` and `make test`.  Both create or
# update .venv from pyproject.toml and build the FMUs first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SOURCES := $(shell find components -name '*.py' -o -name '*.c' -o -name '*.h' | grep -v __pycache__)

.PHONY: all venv tools fmi-sim fmus demo study sweeps sweep-gamma sweep-robust test lint bench bench-sweep clean

all: demo

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# Debian packages the build and the tests need where they are missing
# (docs/interop.md): the mingw-w64 cross compiler for the win64 binaries of
# the native FMUs, wine to run them in the tests, and cmake for fmpy's
# source-FMU build (tests/test_native_sources.py).  A quick check when they
# are there; about a minute of apt-get on a fresh machine.
APT_TOOLS := x86_64-w64-mingw32-gcc:gcc-mingw-w64-x86-64 x86_64-w64-mingw32-objdump:binutils-mingw-w64-x86-64 \
	wine:wine wine64:wine64 cmake:cmake
SUDO := $(if $(filter 0,$(shell id -u)),,sudo)

tools:
	@missing=""; for t in $(APT_TOOLS); do \
	  command -v $${t%%:*} >/dev/null 2>&1 || [ -x /usr/lib/wine/$${t%%:*} ] || missing="$$missing $${t#*:}"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  $(SUDO) apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends $$missing; \
	fi

# fmi-sim, a Rust FMI host that tests/test_fmi_sim.py runs every FMU in
# (docs/interop.md): built from crates.io once, about 12 minutes on a busy
# 2-core machine; it needs libclang.  Quick when installed.
FMI_SIM_VERSION := 0.7.0
CARGO ?= $(or $(shell command -v cargo),$(HOME)/.cargo/bin/cargo)

fmi-sim:
	@command -v fmi-sim >/dev/null 2>&1 || [ -x $(HOME)/.cargo/bin/fmi-sim ] || { \
	  dpkg -s libclang-dev >/dev/null 2>&1 || { $(SUDO) apt-get update -q && \
	    DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends libclang-dev; }; \
	  nice $(CARGO) install fmi-sim --version $(FMI_SIM_VERSION); }

fmus/.built: $(STAMP) $(SOURCES) | tools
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

# one worker per core (pytest-xdist); a test file stays on one worker, so its
# module fixtures (recorded runs, built FMUs) are made once; the heaviest files
# first, in conftest.py's order (docs/testing.md).  The suite makes and removes many
# small files (extracted FMUs, run outputs): in RAM (/dev/shm, where it has 2 GB
# free) that is about twice as fast as on a virtual disk.  TEST_TMPDIR=dir sets it.
TEST_TMPDIR ?= $(shell df -Pk /dev/shm 2>/dev/null | awk 'NR == 2 && $$4 > 2097152 {print "/dev/shm"}')

test: fmus fmi-sim
	$(if $(TEST_TMPDIR),TMPDIR=$(TEST_TMPDIR) )$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder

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
