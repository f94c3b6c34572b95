# `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export DRAKE_ALLOW_NETWORK ?= lcm:meshcat
export MPLBACKEND ?= Agg
# NumPy and SciPy ship separate OpenBLAS thread pools; switching between them costs
# ~10 ms per call on 2 cores. One thread each keeps the GP math fast and steady.
export OPENBLAS_NUM_THREADS ?= 1
# This checkout's package first, whichever checkout the venv's editable install names
# (a venv shared by two worktrees points at the one that installed last).
export PYTHONPATH := $(CURDIR)$(if $(PYTHONPATH),:$(PYTHONPATH))

.PHONY: demo test lint bench diagrams notebooks scene clean ros setup

# ROS 1 from Debian's packages (the ROS transport, the fake PR2 and their tests; docs/pr2.md).
ROS_PACKAGES := ros-core python3-rospy python3-tf2-ros python3-rosbag python3-genpy \
	python3-genmsg python3-geometry-msgs python3-std-msgs python3-tf2-msgs

ros:
	command -v rosmaster >/dev/null 2>&1 && [ -d /usr/lib/python3/dist-packages/tf2_ros ] \
	  || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	       $(ROS_PACKAGES); } \
	  || echo "warning: ROS 1 not installed (the ROS transport and its tests need it)" >&2

$(STAMP): pyproject.toml
	command -v dot >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq graphviz; } \
	  || echo "warning: graphviz not installed (drake-phri render-diagram needs dot)" >&2
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,cluster]'
	touch $(STAMP)

# Only the set-up (the venv, graphviz, ROS 1): what the dry run of docs/pr2.md needs.
setup: $(STAMP) ros

demo: $(STAMP)
	$(VENV)/bin/drake-phri reproduce --out out/report --scale demo

lint: $(STAMP)
	$(VENV)/bin/ruff check drake_phri tests bench

test: lint ros
	$(PY) -m pytest -q

# The notebooks, stored executed (tests/test_notebooks.py checks they are).
notebooks: $(STAMP)
	$(PY) notebooks/build_notebooks.py

# The committed SVGs (tests/test_committed_diagrams.py fails when they go stale).
diagrams: $(STAMP)
	$(VENV)/bin/drake-phri render-diagram --scenario diagrams/sim_default.yaml \
	  --output diagrams/sim_station.svg
	$(VENV)/bin/drake-phri render-diagram --diagram closed_loop --controller pd \
	  --scenario diagrams/sim_equal_partner.yaml --output diagrams/closed_loop.svg

# The scene as a user sees it: a recorded simulate run screenshotted in headless Chromium
# (out/scene/scene.png), failing unless the partner's figure is visible.
scene: $(STAMP)
	command -v chromium-headless-shell >/dev/null 2>&1 || command -v chromium >/dev/null 2>&1 \
	  || { apt-get update -qq && apt-get install -y -qq chromium-headless-shell; }
	$(PY) -m drake_phri.experiments.scene_check --out out/scene

bench: $(STAMP)
	# bench/_*.py are helpers of the scripts, not benchmarks.
	for f in bench/[!_]*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
