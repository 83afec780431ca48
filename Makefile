# Entry points of the repository: `make demo`, `make test` (see README.md).
# Every target works from a fresh clone; nothing needs to be sourced beforehand.
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
.DEFAULT_GOAL := build

ROOT := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
VENV := $(ROOT)/.venv
PY := $(VENV)/bin/python
WS := $(ROOT)/ros2_ws
PACKAGES := task_recognition sot_sim
VENV_STAMP := $(VENV)/.make-venv.stamp

# One ROS domain per make invocation (valid Fast DDS ids: 0-101, 215-232); `make test DOMAIN_ID=42` overrides. For the
# tests it is only where the search starts: each test claims a domain id no other run holds (test/conftest.py).
DOMAIN_ID ?= $$(( $$$$ % 90 + 10 ))

# Prefix of every recipe that talks ROS: the colcon overlay over the pip-installed ROS 2 of the venv (what
# `source ros2_ws/install/setup.bash` sets up, minus its PYTHONPATH: python imports src/ through the venv's
# editable installs), discovery limited to this host.
AMENT_PREFIX := $(WS)/install/sot_sim:$(WS)/install/task_recognition:$(VENV)
WITH_ROS = export AMENT_PREFIX_PATH=$(AMENT_PREFIX) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	ROS_DOMAIN_ID=$(DOMAIN_ID) PATH=$(VENV)/bin:$$PATH &&

.PHONY: venv build test demo bags bench clean

venv: $(VENV_STAMP)

# Debian ships `venv` separately (python3-venv); as root (CI) install it, otherwise say what is missing.
$(PY):
	@command -v python3 >/dev/null || { echo "error: python3 not found: apt-get install python3" >&2; exit 1; }
	@if ! python3 -m venv $(VENV) >/dev/null 2>&1; then \
	  rm -rf $(VENV); \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "python3 -m venv failed: installing python3-venv with apt-get"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null; \
	    python3 -m venv $(VENV); \
	  else \
	    echo "error: 'python3 -m venv' failed: install python3-venv (sudo apt-get install python3-venv)" >&2; \
	    exit 1; \
	  fi; \
	fi

# The pinocchio wheel links the system OpenMP runtime (libgomp1, not in minimal Debian images): as root
# install it with apt-get, otherwise say what is missing.
SYSTEM_LIBS := libgomp.so.1:libgomp1
define check_system_libs
	@for entry in $(SYSTEM_LIBS); do \
	  lib=$${entry%%:*}; pkg=$${entry##*:}; \
	  if ! /sbin/ldconfig -p 2>/dev/null | grep -q "$$lib"; then \
	    if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	      echo "$$lib not found: installing $$pkg with apt-get"; \
	      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$pkg >/dev/null; \
	    else \
	      echo "error: $$lib not found: install $$pkg (sudo apt-get install $$pkg)" >&2; exit 1; \
	    fi; \
	  fi; \
	done
endef

# Optional programs: the browser tests of the HTML report run in Debian's headless `chromium`. As root
# install it with apt-get; otherwise say that those tests will be skipped (not an error).
SYSTEM_TOOLS := chromium:chromium
define check_system_tools
	@for entry in $(SYSTEM_TOOLS); do \
	  tool=$${entry%%:*}; pkg=$${entry##*:}; \
	  if ! command -v "$$tool" >/dev/null; then \
	    if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	      echo "$$tool not found: installing $$pkg with apt-get"; \
	      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$pkg >/dev/null \
	        || echo "warning: could not install $$pkg: the tests that need $$tool will be skipped" >&2; \
	    else \
	      echo "note: $$tool not found: the tests that need it will be skipped (sudo apt-get install $$pkg)" >&2; \
	    fi; \
	  fi; \
	done
endef

# Pinned dependencies, then both packages in editable mode (source edits show up without reinstalling).
$(VENV_STAMP): $(ROOT)/requirements.txt $(foreach p,$(PACKAGES),$(ROOT)/src/$(p)/setup.py $(ROOT)/src/$(p)/setup.cfg) | $(PY)
	$(check_system_libs)
	$(check_system_tools)
	$(PY) -m pip install -q -r $(ROOT)/requirements.txt
	$(PY) -m pip install -q --no-deps $(foreach p,$(PACKAGES),-e $(ROOT)/src/$(p))
	touch $@

build: venv
	cd $(WS) && AMENT_PREFIX_PATH=$(VENV) $(VENV)/bin/colcon build

test: build
	$(WITH_ROS) cd $(ROOT) && $(PY) -m pytest test/ -q

demo: build
	$(WITH_ROS) cd $(ROOT) && $(PY) -m task_recognition.demo

bags: build
	$(WITH_ROS) cd $(ROOT) && $(PY) -m sot_sim.record_all && $(PY) -m sot_sim.record_all --mocap \
		&& $(VENV)/bin/task-recognition calibrate bags/paper_mocap/calibration

bench: build
	$(WITH_ROS) cd $(ROOT) && $(VENV)/bin/task-recognition bench accuracy && $(VENV)/bin/task-recognition bench speed \
		&& $(VENV)/bin/task-recognition bench ik && $(VENV)/bin/task-recognition bench batch \
		&& $(VENV)/bin/task-recognition bench accuracy --mocap \
		&& $(VENV)/bin/task-recognition bench accuracy --family physics --count 100 --seed 1 --methods robust

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
