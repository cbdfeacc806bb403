# akhcfs-sumo. Every target sets up the virtual environment on first use (no separate step needed).
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
AKHCFS := $(VENV)/bin/akhcfs
STAMP := $(VENV)/.installed
# torch is installed explicitly first: 2.13.0 is the CPU build this project is tested with (a bare `torch`
# requirement can pull a multi-GB CUDA build). Override, e.g. TORCH="torch==2.14.1", where needed.
TORCH ?= torch==2.13.0

SCENARIO ?= HAAA
CONTROLLER ?= cacc
EVENTS ?=
EVENT ?=
SPLIT ?= test
STEPS ?=
PYTEST_ARGS ?=
# the suite runs on every core (pytest-xdist); TEST_WORKERS=0 runs it in one process
TEST_WORKERS ?= auto
CONTROLLERS ?= td3,hcfs,akhcfs,cacc
SEEDS ?= 0
WORKERS ?= 2
BACKEND ?= process
NAME ?= evaluation$(if $(DATA),_$(notdir $(DATA)))
STRESS ?= 1
STUDY_OUT ?=
STUDY_SEEDS ?=
QUICK ?=
DATA ?=
BENCH_OUT ?= benchmarks
BENCH_ARGS ?=
DATA_ARG = $(if $(DATA),--data $(DATA))

.PHONY: setup test test-fast lint experiment gui bench net data train evaluate study help clean

help:
	@echo "make experiment SCENARIO=HAAA CONTROLLER=cacc [EVENTS=N]   headless runs of every test event"
	@echo "  DATA=us101 (the paper's site) | openacc | i80 (default) | PATH   on experiment, gui, evaluate"
	@echo "make test                                                  the whole test suite (slow tests too)"
	@echo "make gui SCENARIO=HAAA EVENT=<id>                          one run in sumo-gui"
	@echo "make evaluate [EVENTS=N WORKERS=2 BACKEND=process|ray]       the paper-scale sweep and its report"
	@echo "make train [RESUME=1]                                      train and ship the TD3 policy"
	@echo "make study [STUDY_SEEDS=0-4 WORKERS=2 BACKEND=.. QUICK=1]    TD3 spectrum: do the hybrids rescue it? (docs/study.md)"
	@echo "make bench | lint | setup | net | data"

# The last step builds the batch driver's C++ fast step in place (csrc/, nanobind from [dev], against the venv's
# libsumo), saying so in one line; where it cannot be built, batches run on the pure-Python path and say so.
$(STAMP): pyproject.toml setup.py csrc/fast_step.cpp csrc/nanobind_core.cpp
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -e '.[dev]'
	@$(PY) setup.py --quiet build_ext --inplace
	touch $(STAMP)

setup: $(STAMP)

test: $(VENV)/.extras
	$(PY) -m pytest -n $(TEST_WORKERS) $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) -m "not slow" $(PYTEST_ARGS)

# ruff, then the type check: mypy reads mypy.ini at the repository root, whose `files` decide what is checked.
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests setup.py $(wildcard benchmarks)
	$(VENV)/bin/mypy

experiment: $(STAMP)
	$(AKHCFS) experiment --scenario $(SCENARIO) --controller $(CONTROLLER) --split $(SPLIT) \
		$(if $(EVENTS),--events $(EVENTS)) $(DATA_ARG)

gui: $(STAMP)
	$(AKHCFS) gui --scenario $(SCENARIO) --controller $(CONTROLLER) $(if $(EVENT),--event $(EVENT)) \
		$(if $(STEPS),--steps $(STEPS)) $(DATA_ARG)

# Train the TD3 policy (controllers/td3.yaml) and ship it as controllers/td3_policy.pt with its curve and log.
# TRAIN_STEPS=N: N transitions instead of total_steps (CI trains a short one).
train: $(STAMP)
	$(AKHCFS) train --out runs/td3 --export controllers/td3_policy.pt $(if $(RESUME),--resume,--force) \
		$(if $(TRAIN_STEPS),--steps $(TRAIN_STEPS))

# Tests and benchmarks also use Ray (sweep backend) and Stable-Baselines3 (throughput reference): install once.
$(VENV)/.extras: $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,sb3,ray]'
	touch $(VENV)/.extras

bench: $(VENV)/.extras
	$(AKHCFS) bench --out $(BENCH_OUT) $(BENCH_ARGS)

# The paper's Section 4.3 evaluation (every test event x 15 scenarios x controllers, + stress events), then the report.
evaluate: $(if $(filter ray,$(BACKEND)),$(VENV)/.extras,$(STAMP))
	$(AKHCFS) evaluate --controllers $(CONTROLLERS) --scenarios all --split $(SPLIT) $(if $(EVENTS),--events $(EVENTS)) \
		--seeds $(SEEDS) --workers $(WORKERS) --backend $(BACKEND) --name $(NAME) $(if $(filter 1,$(STRESS)),--stress) $(DATA_ARG)
	$(AKHCFS) report --name $(NAME)

# The TD3-spectrum study (docs/study.md): TD3 seeds (+ policy_delay 500), best/mid/last policies, td3/hcfs/akhcfs with each on
# every test event x 15 scenarios, CACC twice; resumable (rerun the same command). QUICK=1: the tiny CI version.
study: $(if $(filter ray,$(BACKEND)),$(VENV)/.extras,$(STAMP))
	$(AKHCFS) study --workers $(WORKERS) --backend $(BACKEND) $(if $(STUDY_SEEDS),--seeds $(STUDY_SEEDS)) \
		$(if $(STUDY_OUT),--out $(STUDY_OUT)) $(if $(filter 1,$(QUICK)),--quick)

# Rebuild the SUMO network from its sources (tests check the committed one is what this produces).
net: $(STAMP)
	cd sumo_net && ../$(VENV)/bin/netconvert -c netconvert.netccfg
	cd sumo_net && ../$(PY) make_roads.py && ../$(VENV)/bin/netconvert -c roads.netccfg

# Rebuild the shipped catalogues (I-80, US-101, OpenACC) from the dev sources in ../shared (not needed to run anything).
data: $(STAMP)
	$(AKHCFS) data build

clean:
	rm -rf .pytest_cache .ruff_cache .mypy_cache build dist experiments/results/tmp*
