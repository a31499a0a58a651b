# upspru_dynamics: `make run` and `make test` are the two commands (README).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# A sourced ROS 2 Jazzy install is used instead of the PyPI wheels.
ROS_FROM_SYSTEM := $(filter jazzy,$(ROS_DISTRO))

.PHONY: setup test test-unit run bench bench-node bench-loop fuzz fuzz-plant fuzz-cli soak \
	soak-loop overload identify-demo payload-demo design-demo bench-design clean

setup: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
ifeq ($(ROS_FROM_SYSTEM),jazzy)
	python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q $$(grep -v -E '^(ros-|#)' requirements.txt | grep -v '^$$')
else
	python3 -m venv $(VENV)
	$(PY) -m pip install -q -r requirements.txt
endif
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	# setup.cfg installs the executables where ros2 run looks (lib/upspru_dynamics);
	# the command-line tools also go on the venv's PATH
	ln -sf ../lib/upspru_dynamics/upspru_dynamics $(VENV)/bin/upspru_dynamics
	touch $(STAMP)

# Every test: test/unit, test/ros (DDS), test/slow (Dask clusters, kills and resumes) and
# test/lint (ament_flake8, ament_pep257 over the repository: ~24 s of one core).
test: setup
	$(PY) -m pytest -q test

# The tests that start no ROS process (no DDS): a quick check while developing, on every
# core (pytest-xdist; each worker takes the next test as it frees up).
test-unit: setup
	$(PY) -m pytest -q -n auto --dist worksteal test/unit

# The closed loop demo_setpoints -> dynamics_node -> plant_node on the packaged defaults
# (DURATION=s to stop; USE_FEEDFORWARD=false: the drives as PD alone; PLANT_MODEL=robot.yaml).
run: setup
	$(PY) -m upspru_dynamics.nodes.run_demo

bench: setup
	$(PY) -m bench.bench_core

bench-node: setup
	$(PY) -m bench.bench_node $(ARGS)

# The closed loop at 1 kHz for 30 s: commands lost, real-time factor, plant step time, CPU.
bench-loop: setup
	$(PY) -m bench.bench_closed_loop

# Topic-level fuzzing of dynamics_node, >= 100,000 hostile setpoints (SEED=n replays a run).
fuzz: setup
	$(PY) -m bench.fuzz_node --count $${COUNT:-100000} $${SEED:+--seed $$SEED}

# Hostile actuator/command JointStates to plant_node, checked against its loop (SEED=n replays).
fuzz-plant: setup
	$(PY) -m bench.fuzz_plant --count $${COUNT:-20000} $${SEED:+--seed $$SEED}

# Broken files and option values for every subcommand, EXAMPLES random ones per kind (in-process;
# make test-unit runs the same test with a few fixed examples).
fuzz-cli: setup
	UPSPRU_CLI_FUZZ_EXAMPLES=$${EXAMPLES:-2000} $(PY) -m pytest -q -n auto \
		test/unit/test_cli_bad_input.py

# 10 minutes at 1 kHz: memory, loss against a bare relay, latency per minute (not in CI).
soak: setup
	$(PY) -m bench.soak_node

# The closed loop for 30 min (DURATION=s to shorten; ARGS=--max-latency 0.01): a line a minute
# of the stamps behind the clock, steps against commands, losses, tracking, CPU and RSS.
soak-loop: setup
	$(PY) -m bench.soak_loop $${DURATION:+--seconds $$DURATION} $(ARGS)

# 2x, 5x, 10x the nominal 1 kHz for 10 s each, then 1 kHz: served, lost, latency (not in CI).
overload: setup
	$(PY) -m bench.overload_node

# excite -> simulate on config/robot.example-true.yaml (noisy log) -> identify -> validation
# on the reference example: torque against the true robot, tracking with each feedforward.
identify-demo: setup
	$(PY) -m bench.identify_demo

# The closed loop at 1 kHz on a plant carrying 1.5 kg off-centre, dynamics_node estimating and
# adapting, a second load put on midway: the estimate against the truth each second.
payload-demo: setup
	$(PY) -m bench.payload_demo $(ARGS)

# design of the packaged robot against the reference example and a second motion, with the
# packaged workspace and motor catalog, on the local Dask cluster; prints the improvements.
design-demo: setup
	$(PY) -m bench.design_demo $(ARGS)

# design evaluations/s with 1 and 2 local workers, the plain loop, a 5,000-design study.
bench-design: setup
	$(PY) -m bench.bench_design $(ARGS)

clean:
	rm -rf $(VENV) build install log .pytest_cache
