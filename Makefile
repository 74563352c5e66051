# gazebench: `make help` lists the targets.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The torch/torchvision builds pip takes from this machine's disk (no multi-GB download).
TORCH_SPEC ?= torch==2.14.1 torchvision==0.29.1
export MUJOCO_GL ?= egl
# pytest-xdist workers for `make test` and `make test-slow`, each test file on one worker (its
# module fixtures built once). On 2 cores 2 workers took the fast suite from 338 s to 209 s and
# the slow one from 40+ min to 14 min: the tests wait on subprocesses, files and start-up as
# much as they compute. TEST_JOBS=0 runs them in this process, one after another.
TEST_JOBS ?= 2
PYTEST_PARALLEL := $(if $(filter 0,$(TEST_JOBS)),,-n $(TEST_JOBS) --dist loadfile)
# bash for `set -o pipefail`: a failing stage of `make demo` must fail the target, not be
# hidden behind its `| tee`.
SHELL := /bin/bash

.DEFAULT_GOAL := help
.PHONY: help setup setup-browser test test-slow test-slurm test-all demo bench results device-check lint format clean-runs

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-11s %s\n", $$1, $$2}'

setup: $(STAMP) ## create .venv and install gazebench (editable) with the dev and bench extras

$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH_SPEC)
	$(BIN)/pip install -q -e '.[dev,bench]'
	@touch $(STAMP)

setup-browser: setup ## Debian's chromium + chromedriver and selenium, for the report.html browser test
	command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
		{ apt-get update && apt-get install -y chromium chromium-driver; }
	$(BIN)/pip install -q 'selenium>=4.20'

test: setup ## run the fast test suite (tiny configs, in-process; about 3.5 min on 2 cores)
	$(BIN)/pytest -q $(PYTEST_PARALLEL)

test-slow: setup ## run the slow end-to-end tests (subprocesses, ablations, the wheel); CI runs it after `make test`
	$(BIN)/pytest -q -m 'slow and not heavy' $(PYTEST_PARALLEL)

test-slurm: setup ## bring up a one-node Slurm cluster here (scripts/slurm_local.sh), run grids on it, take it down
	@set -e; trap 'bash scripts/slurm_local.sh down' EXIT; \
	if ! up=$$(bash scripts/slurm_local.sh up); then \
		if [ -n "$(SLURM_UP_OPTIONAL)" ]; then \
			echo "test-slurm: warning: no Slurm cluster could be brought up here; the Slurm tests are skipped" >&2; exit 0; \
		fi; exit 1; \
	fi; \
	eval "$$up"; \
	GAZEBENCH_REQUIRE_SLURM=1 $(BIN)/pytest -q -m slurm tests/test_slurm.py

test-all: setup ## run every test: the slow end-to-end ones and the heavy default-setting runs too
	$(BIN)/pytest -q -m ""

demo: setup ## the main job: a gaze model, then PPO with weighted gaze fusion, then eval beside random and the oracle
	@set -eo pipefail; \
	gaze=$$($(BIN)/gazebench train-gaze experiment=demo | tee /dev/stderr | tail -n 1); \
	ppo=$$($(BIN)/gazebench train-ppo experiment=demo fusion=weighted gaze=learned gaze.checkpoint=$${gaze#run_dir=} | tee /dev/stderr | tail -n 1); \
	ev=$$($(BIN)/gazebench eval checkpoint=$${ppo#run_dir=} episodes=50 split=test baselines=true video=true | tee /dev/stderr | tail -n 1); \
	echo "learning curve: $${ppo#run_dir=}/learning_curve.png"; \
	echo "eval video:     $${ev#run_dir=}/eval.mp4"

bench: setup ## throughput figures: env vs raw render, PPO vs Stable-Baselines3
	$(BIN)/gazebench bench all

results: setup ## rerun every experiment behind docs/results/ (resumable; about 28 h on 2 cores; ONLY="gaze bench" for some)
	$(BIN)/python scripts/make_results.py $(if $(ONLY),--only $(ONLY),)

device-check: setup ## on a CUDA machine: experiment=seed000_full (224 px, ResNet18) frames/s and GPU busy share, workers on all cores, frozen backbone
	GAZEBENCH=$(BIN)/gazebench scripts/device_check.sh

lint: setup ## ruff check and format check
	$(BIN)/ruff check gazebench tests
	$(BIN)/ruff format --check gazebench tests

format: setup ## apply ruff's fixes and formatting
	$(BIN)/ruff check --fix gazebench tests
	$(BIN)/ruff format gazebench tests

clean-runs: ## delete everything under runs/ (keeps runs/.gitkeep)
	find runs -mindepth 1 ! -name .gitkeep -exec rm -rf {} +
