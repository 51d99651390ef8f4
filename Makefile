# somtd developer commands. `make help` lists them.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
CONFIG ?= configs/gridworld.yaml
TORCH_VERSION ?= 2.13.0
# Optional: the CPU wheel index, for machines whose pip reaches the public index (there plain torch==X may
# pull a CUDA build of several GB): make install TORCH_INDEX=https://download.pytorch.org/whl/cpu
TORCH_INDEX ?=
# Test workers (pytest-xdist): one per core; each runs one torch thread (tests/conftest.py). TEST_JOBS=0: serial.
TEST_JOBS ?= $(shell nproc 2>/dev/null || echo 2)

.DEFAULT_GOAL := help
.PHONY: help install test test-fast lint train sweep tensorboard bench bench-quick reproduce clean

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  make %-12s %s\n", $$1, $$2}'

install: ## create .venv, install torch (pinned; TORCH_INDEX=<url> for a CPU wheel index) first, then somtd
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==$(TORCH_VERSION) $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/pip install -q -e '.[dev,sweep]'
	@$(BIN)/python -c "import torch; print('make install: torch', torch.__version__, '(CUDA ' + torch.version.cuda + ' build)' if torch.version.cuda else '(CPU build)')"

test: ## the whole test suite, slow learning tests included (what CI runs), one worker per core
	$(BIN)/pytest -n $(TEST_JOBS) --dist worksteal

test-fast: ## the suite without the slow learning tests
	$(BIN)/pytest -n $(TEST_JOBS) --dist worksteal -m 'not slow'

lint: ## ruff check and format check
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

train: ## train one config: make train CONFIG=configs/khepera.yaml
	$(BIN)/somtd-train --config $(CONFIG)

sweep: ## the paper's gridworld swept over SOM size x online sigma, 10 seeds (somtd-sweep)
	$(BIN)/somtd-sweep --config configs/sweep_gridworld.yaml --grid agent.som.rows+agent.som.cols=6,8,10,12 \
		--grid online.sigma=0.1,0.25,0.5,1 --seeds 10

tensorboard: ## serve TensorBoard on the runs/ directory
	$(BIN)/tensorboard --logdir runs

bench: ## run every benchmark (figures for BENCHMARKS.md; ~15 min; installs the peer SOM libraries)
	$(BIN)/pip install -q -e '.[dev,sweep,bench]'
	$(BIN)/python scripts/bench_core.py
	$(BIN)/python scripts/bench_som.py
	$(BIN)/python scripts/bench_khepera_env.py
	$(BIN)/python scripts/bench_khepera.py
	$(BIN)/python scripts/bench_sweep.py

bench-quick: ## every benchmark in quick mode (CI smoke: checks they run, asserts nothing about speed)
	$(BIN)/python scripts/bench_core.py --quick
	$(BIN)/python scripts/bench_som.py --quick
	$(BIN)/python scripts/bench_khepera_env.py --quick
	$(BIN)/python scripts/bench_khepera.py --quick
	$(BIN)/python scripts/bench_sweep.py --quick
	$(BIN)/python scripts/bench_planning.py --quick
	$(BIN)/python scripts/bench_classic.py --quick
	$(BIN)/python scripts/reproduce_control.py --quick

reproduce: ## reproduce the paper's figures (gridworld, Khepera) into docs/results/
	$(BIN)/python scripts/reproduce_gridworld.py
	$(BIN)/python scripts/reproduce_khepera.py

clean: ## remove caches and build outputs (keeps .venv and runs/)
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
