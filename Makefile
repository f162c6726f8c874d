# One entry point per job. Both create .venv if it is missing and install the project into it
# (non-editable: `pip install -e .` would not install the ament index marker and package.xml).
# Every ROS process stays on loopback and gets a domain of its own for this run.
VENV        ?= .venv
PYTHON      ?= python3
BIN         := $(VENV)/bin
STAMP       := $(VENV)/.mrr_ftc-installed
SOURCES     := setup.py setup.cfg package.xml requirements.txt resource/mrr_ftc \
               $(shell find mrr_ftc_nodes mrr_sim_bridge config launch -type f -not -name '*.pyc' 2>/dev/null)

export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))
ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 90 + 1 )))
export ROS_DOMAIN_ID

.PHONY: demo test bench soak install clean

install: $(STAMP)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=23.2"

# build/ emptied first: setuptools installs whatever an earlier layout left in build/lib.
$(STAMP): $(BIN)/python $(SOURCES)
	$(BIN)/pip install --quiet -r requirements.txt
	rm -rf build
	$(BIN)/pip install --quiet --no-deps --force-reinstall .
	touch $@

demo: $(STAMP)
	$(BIN)/mrr demo

# The ROS-free unit and offline scenario tests on both cores, each file on one worker (a
# module fixture, such as the campaign's, runs once); the integration tests (node processes
# under timing bounds: leases, lockstep rates) one at a time, on a quiet machine.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=10 test/unit test/scenario
	$(BIN)/python -m pytest -q --durations=20 test/integration

bench: $(STAMP)
	$(BIN)/python bench/bench_offline.py
	$(BIN)/python bench/bench_scaling.py
	$(BIN)/python bench/bench_lockstep.py
	$(BIN)/python bench/bench_loss.py
	$(BIN)/python bench/bench_isolation.py
	$(BIN)/python bench/bench_record.py

soak: $(STAMP)
	$(BIN)/python bench/bench_soak.py --minutes 60

clean:
	rm -rf $(VENV) build install log results *.egg-info
