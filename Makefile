# vs_grasping: two commands do everything on a fresh Debian 12 machine (as root).
#   make demo   install what is missing, build, run the simulated robot headless
#   make test   same set-up, then every test (pytest, gtest, rostest)
# Both are idempotent: stamps skip the set-up steps whose inputs did not change.

SHELL := /bin/bash
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
VENV := $(ROOT)/.venv
# Catkin workspace: a hidden source space (.ws/src/vs_grasping -> this folder; roslaunch's
# file search skips hidden folders, so it never loops through the link) and build + devel spaces
# under build/ (rosrun ignores executables below <package>/build/, so it finds each one once).
WS := $(ROOT)/.ws
BUILD := $(ROOT)/build
# catkin_make resets the devel space to <ws>/devel unless told otherwise: always pass both.
# parallel jobs of catkin_make: compiling, and rostests (each starts a simulator; more than the
# cores makes the sims crawl past their wall-clock time limits)
JOBS ?= 2
CATKIN_MAKE := catkin_make -j$(JOBS) --build $(BUILD)/catkin -DCATKIN_DEVEL_PREFIX=$(BUILD)/devel
STAMPS := $(ROOT)/.build
OUT ?= $(ROOT)/out
PY := $(VENV)/bin/python3
APT_PACKAGES := $(shell grep -v '^\s*\#' $(ROOT)/apt-packages.txt)
# Run a command inside the built environment (venv first on PATH, catkin workspace sourced).
IN_ENV := source $(ROOT)/env.sh &&
# A master port of our own, so a demo or test never talks to someone else's roscore.
DEMO_PORT ?= 11611

.PHONY: all setup deps venv build demo test pytest rostests clean distclean

all: build

setup: deps venv

# Debian packages: apt-get only when one of them is missing.
deps: $(STAMPS)/apt.stamp
$(STAMPS)/apt.stamp: $(ROOT)/apt-packages.txt
	@mkdir -p $(STAMPS)
	@if dpkg-query -W -f='$${Status}\n' $(APT_PACKAGES) 2>/dev/null | grep -qv 'install ok installed' \
	    || [ $$(dpkg-query -W -f='$${Status}\n' $(APT_PACKAGES) 2>/dev/null | wc -l) -lt $(words $(APT_PACKAGES)) ]; then \
	  echo "== installing Debian packages"; \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $(APT_PACKAGES); \
	else echo "== Debian packages present"; fi
	@touch $@

# Python venv from Debian's interpreter (sees Debian's ROS modules), plus pinned PyPI packages.
venv: $(STAMPS)/venv.stamp
$(STAMPS)/venv.stamp: $(ROOT)/requirements.txt $(STAMPS)/apt.stamp
	@mkdir -p $(STAMPS)
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r $(ROOT)/requirements.txt
	@touch $@

# Catkin workspace in an ignored folder, linking this package; Release build.
build: setup
	@mkdir -p $(WS)/src
	@ln -sfn $(ROOT) $(WS)/src/vs_grasping
	@rm -rf $(WS)/devel $(WS)/build   # strays from a bare catkin_make would shadow build/devel
	@export PATH=$(VENV)/bin:$$PATH && cd $(WS) && $(CATKIN_MAKE) -DCMAKE_BUILD_TYPE=Release -DCATKIN_ENABLE_TESTING=ON -DPYTHON_EXECUTABLE=$(PY) \
	  > $(STAMPS)/catkin_make.log 2>&1 || { tail -n 60 $(STAMPS)/catkin_make.log; echo "catkin_make failed (full log: $(STAMPS)/catkin_make.log)"; exit 1; }
	@echo "== built ($(WS))"

# The main job: the simulated robot, headless, grasps a bottle through /grasp_object; prints the
# result and the episode plot's path (launch/demo.launch).
demo: build
	@mkdir -p $(OUT) && rm -f $(OUT)/demo_result.json
	@$(IN_ENV) export ROS_MASTER_URI=http://localhost:$(DEMO_PORT) && \
	  roslaunch -p $(DEMO_PORT) vs_grasping demo.launch out_dir:=$(OUT)
	@python3 -c "import json,sys; r=json.load(open('$(OUT)/demo_result.json')); print('== demo', 'succeeded' if r['success'] else 'FAILED', r); sys.exit(0 if r['success'] else 1)"

# Every test: pytest (ROS-free cores), then gtest + rostest through catkin; one summary line.
test: build
	@rm -rf $(BUILD)/catkin/test_results $(STAMPS)/pytest.xml
	@set +e; \
	  $(IN_ENV) cd $(ROOT) && python3 -m pytest -q test --junitxml=$(STAMPS)/pytest.xml; \
	  py_rc=$$?; \
	  $(IN_ENV) cd $(WS) && $(CATKIN_MAKE) run_tests > $(STAMPS)/run_tests.log 2>&1; \
	  $(IN_ENV) python3 $(ROOT)/test/summarize_results.py $(STAMPS)/pytest.xml $(BUILD)/catkin/test_results; \
	  sum_rc=$$?; \
	  [ $$py_rc -eq 0 ] && [ $$sum_rc -eq 0 ]

clean:
	rm -rf $(BUILD) $(STAMPS)/catkin_make.log

distclean:
	rm -rf $(WS) $(BUILD) $(VENV) $(STAMPS) $(OUT)
