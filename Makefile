# Two entry points: `make run` (the main job) and `make test` (the suite CI runs).
# Both create the virtual environment in .venv/ when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# the editable install maps each module file at install time: a new or removed module reinstalls
MODULES := $(shell find geardyn_ros -name '*.py' -not -path '*/__pycache__/*' | sort | cksum | cut -d' ' -f1)
STAMP := $(VENV)/.installed-$(MODULES)

.PHONY: run test lint bench soak validate bags clean

$(STAMP): pyproject.toml msg_defs/geardyn_msgs/CMakeLists.txt $(wildcard msg_defs/geardyn_msgs/msg/*.msg)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	rm -f $(VENV)/.installed*
	touch $(STAMP)

run: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST} $(BIN)/geardyn node

# on two workers, then alone what checks wall-clock behaviour (a replay's timing, the soak)
test: $(STAMP)
	$(BIN)/ruff check geardyn_ros tests scripts
	$(BIN)/python -m pytest -n 2 -m "not serial"
	$(BIN)/python -m pytest -m serial

bench: $(STAMP)
	$(BIN)/python scripts/bench_stepper.py
	$(BIN)/python scripts/bench_node.py
	$(BIN)/python scripts/bench_replay.py
	$(BIN)/python scripts/bench_sweep.py
	$(BIN)/python scripts/bench_trajectory.py
	$(BIN)/python scripts/bench_headroom.py
	$(BIN)/python scripts/bench_contact.py
	$(BIN)/python scripts/bench_bearings.py

soak: $(STAMP)
	$(BIN)/python scripts/soak_node.py

validate: $(STAMP)
	$(BIN)/geardyn validate --out docs/validation

bags: $(STAMP)
	$(BIN)/python scripts/make_bags.py

clean:
	rm -rf $(VENV) build *.egg-info
