# twsbr build entry points. `make PYTHON=python3.12 venv` picks another interpreter
# (remove .venv first when switching).
PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.stamp
PIP_INSTALL := $(VPY) -m pip install --disable-pip-version-check

# twsbr_core first (the ROS packages depend on it), then every other src/*/ package
# that has a setup.py or pyproject.toml.
SRC_PKGS = $(wildcard src/twsbr_core/) $(filter-out src/twsbr_core/,$(sort $(wildcard src/*/)))

# Processes started from make talk DDS only over loopback, and find the ament
# index of packages pip installed into the venv (share/ament_index under $(VENV)).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))

.PHONY: venv test demo lint lock clean

venv: $(STAMP)

# Redone when requirements.txt (or a package's build files, e.g. a new src/* package)
# is newer than the stamp; the venv itself is only created when $(VPY) is missing.
# Packages are installed editable with --no-deps/--no-build-isolation: every dependency
# is pinned in requirements.txt (pip check verifies nothing is missing), and the build
# uses the pinned setuptools from the venv, so nothing is resolved from an index here.
$(STAMP): requirements.txt $(wildcard src/*/setup.py src/*/setup.cfg src/*/pyproject.toml)
	@test -x $(VPY) || { echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); }
	$(PIP_INSTALL) -r requirements.txt
	@set -e; for d in $(SRC_PKGS); do \
	  if [ -f "$$d/setup.py" ] || [ -f "$$d/pyproject.toml" ]; then \
	    echo "pip install -e $$d"; \
	    $(PIP_INSTALL) --no-deps --no-build-isolation -e "$$d"; \
	  fi; \
	done
	$(VPY) -m pip check
	@touch $@

# Tests always stay on loopback, whatever the caller's environment says.
test: venv
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(VPY) -m pytest -q test

# Paper scenario 1 over the four-node graph in lockstep: metrics on stdout, then the report
# (runs/demo/report/report.html: the verdict first, interactive plots beside the robot's
# animation, the scenario and metrics tables, the figures; the verdict line also on stderr).
demo: venv
	$(VENV)/bin/twsbr-launch --scenario paper_scenario_1 --mode lockstep --out runs/demo
	$(VENV)/bin/twsbr-report runs/demo --out runs/demo/report
	@echo "report: runs/demo/report/report.html (open it in a browser)"

lint: venv
	$(VENV)/bin/ruff check .

# Regenerate requirements.txt from requirements.in with uv (pinned there). Existing pins are
# kept unless requirements.in no longer allows them (LOCK_FLAGS='--upgrade-package NAME' moves
# one). Resolved for CPython 3.11 on manylinux_2_28 x86_64; the same resolution for 3.12 must
# give the same pins, or the lock is left unchanged and this fails.
LOCK_FLAGS ?=
UV_COMPILE = $(VENV)/bin/uv pip compile --quiet --python-platform x86_64-manylinux_2_28 \
	--custom-compile-command 'make lock' requirements.in $(LOCK_FLAGS)
lock: venv
	@set -e; tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	cp requirements.txt "$$tmp/py311.txt"; cp requirements.txt "$$tmp/py312.txt"; \
	$(UV_COMPILE) --python-version 3.11 -o "$$tmp/py311.txt"; \
	$(UV_COMPILE) --python-version 3.12 -o "$$tmp/py312.txt"; \
	grep -v '^ *#' "$$tmp/py311.txt" > "$$tmp/pins311"; grep -v '^ *#' "$$tmp/py312.txt" > "$$tmp/pins312"; \
	if ! diff -u "$$tmp/pins311" "$$tmp/pins312"; then \
	  echo "make lock: Python 3.11 and 3.12 resolve to different pins (diff above); requirements.txt unchanged" >&2; \
	  exit 1; \
	fi; \
	cp "$$tmp/py311.txt" requirements.txt; echo "requirements.txt: $$(wc -l < "$$tmp/pins311") pins"

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache
	find . -path ./.git -prune -o \( -name __pycache__ -o -name '*.egg-info' \) -type d -prune -exec rm -rf {} +
	find src -mindepth 2 -maxdepth 2 -name build -type d -prune -exec rm -rf {} +
