# q2p: the two commands a newcomer needs are `make demo` and `make test`. Both set themselves up.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.q2p-installed
PIP_VERSION := 26.3
PACKAGES := $(sort $(wildcard src/q2p_*))

# DDS discovery never leaves this host; each run picks its own ROS_DOMAIN_ID (tests and launcher).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup test test-fast demo bench bench-realtime bench-robust bench-env results envelope train eval rllib lint clean

# Re-installs only when the requirements or a package's metadata changed.
$(STAMP): requirements.txt $(wildcard src/*/setup.py src/*/setup.cfg src/*/package.xml)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@# A pip new enough for PEP 660 editable installs: an older one falls back to `setup.py develop`,
	@# which honours setup.cfg's [develop] script_dir and puts the executables outside .venv/bin.
	$(PY) -m pip install -q --disable-pip-version-check pip==$(PIP_VERSION)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
		$(foreach p,$(PACKAGES),-e $(p))
	@# Every package's fixed C helpers, beside their sources (fails naming CC without a compiler).
	$(PY) -m q2p_native build
	@touch $@

setup: $(STAMP)

# Two workers: the ROS graph tests one after another on one, the unit tests on the other
# (tests/conftest.py); `$(PY) -m pytest` alone runs everything in one process.
test: setup
	$(PY) -m pytest -n 2 --dist loadgroup

# Unit tests only (no ROS processes): the quick inner loop.
test-fast: setup
	$(PY) -m pytest -m "not ros"

demo: setup
	$(PY) -m q2p_bringup.demo

bench: setup
	$(PY) -m q2p_bench.mpc $(ARGS)

# Real-time graphs on the idle machine and with one core busy (runs/bench/realtime.json); the MPC's
# compiled problem is built first, so no run starts in the C compiler.
bench-realtime: setup
	$(PY) -m q2p_mpc_node.prebuild config/sim.yaml config/vehicles/quad_2kg_tw2.yaml
	$(PY) -m q2p_bench.realtime $(ARGS)

# The sim profile's MPC against plants it does not know (drag, mass, thrust, lag, wind, gusts):
# runs/bench/robust.json and a Markdown table; fails if a cell diverges.
bench-robust: setup
	$(PY) -m q2p_bench.robust $(ARGS)

# The Gymnasium envs' speed (q2p_gym): core, core x2 (AsyncVectorEnv), core x8 in one process, ros, and
# exploring actions with the shield on and off, each beside PyFlyt's fixed-wing env as an anchor (its own
# venv, requirements-pyflyt.txt, made on the first run): runs/bench/env.json (make results: docs/results.md).
bench-env: setup
	$(PY) -m q2p_bench.env $(ARGS)

# docs/results.md from the benchmarks' latest outputs under runs/.
results: setup
	$(PY) scripts/write_results.py

# Training extras (requirements-train.txt: CPU torch, stable-baselines3) beside make test's set,
# --no-deps: the file pins every package (torch's setuptools>=77 is not taken; see the file).
TRAIN_STAMP := $(VENV)/.q2p-train-installed
$(TRAIN_STAMP): requirements-train.txt $(STAMP)
	$(PY) -m pip install -q --disable-pip-version-check --no-deps -r requirements-train.txt
	@touch $@

# PPO (ALGO=sac: SAC) on TASK (heading_altitude or waypoints) over the core backend, 2 envs, seeded,
# at most 25 min of learning per seed: runs/train/<time>_<algo>_<task>/ (model, policy.onnx,
# learning_curve.png, train.json); SEEDS=3 trains seeds 0, 1, 2 into seed-*/ with
# learning_curves.png (the seeds, the autopilot and the trim). Then make eval on it. Fly it:
# q2p-launch --policy runs/train/.../policy.onnx.
TASK ?= heading_altitude
ALGO ?= ppo
SEEDS ?= 1
TRAIN_TIME := $(shell date -u +%Y%m%d-%H%M%S)
TRAIN_OUT ?= runs/train/$(TRAIN_TIME)_$(ALGO)_$(TASK)
train: $(TRAIN_STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST nice -n 19 $(PY) scripts/train_policy.py --task $(TASK) --algo $(ALGO) \
		--seeds $(SEEDS) --out $(TRAIN_OUT) $(ARGS)
	@if [ "$(SEEDS)" = "1" ]; then $(MAKE) --no-print-directory eval RUN=$(TRAIN_OUT); \
	else for d in $(TRAIN_OUT)/seed-*; do $(MAKE) --no-print-directory eval RUN=$$d; done; fi

# The policy of RUN (a training's directory) beside the autopilot, zero, trim and random baselines
# on 20 held-out seeded episodes: RUN/eval.json (eval-waypoints.json), eval.png, flights.png.
RUN ?= $(lastword $(sort $(wildcard runs/train/*_$(TASK))))
eval: $(TRAIN_STAMP)
	@test -n "$(RUN)" || { echo "make eval: RUN=runs/train/<dir> (no training of $(TASK) under runs/train)"; exit 2; }
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST nice -n 19 $(PY) scripts/eval_policy.py $(RUN) $(EVAL_ARGS)

# RLlib (Ray) PPO over the core env with 1 and 2 env runners: the sample throughput of each
# (runs/rllib/throughput.json). requirements-rllib.txt installs beside the training extras.
RLLIB_STAMP := $(VENV)/.q2p-rllib-installed
$(RLLIB_STAMP): requirements-rllib.txt $(TRAIN_STAMP)
	$(PY) -m pip install -q --disable-pip-version-check --no-deps -r requirements-rllib.txt
	@touch $@

rllib: $(RLLIB_STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) scripts/rllib_example.py $(ARGS)

# The mimicry envelope on the in-process loop (no ROS), over the cores: runs/envelope/.
envelope: setup
	$(VENV)/bin/q2p-envelope

lint: setup
	$(PY) -m ruff check src tests scripts

clean:
	rm -rf build install log runs .pytest_cache
