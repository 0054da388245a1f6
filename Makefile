# vs_grasping: two commands do everything on a fresh Debian 12 machine (as root).
#   make demo   install what is missing, build, run the simulated robot headless
#   make test   same set-up, then every test (pytest, gtest, rostest)
# Both are idempotent: stamps skip the set-up steps whose inputs did not change.

SHELL := /bin/bash
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
VENV := $(ROOT)/.venv
# Catkin workspace: a hidden source space whose package folder .ws/src/vs_grasping holds one link
# per visible entry of this folder (not a link to this folder: then the package would contain its
# own workspace, and rosrun's `find -L` would print "File system loop detected" on every call),
# and build + devel spaces under build/ (rosrun ignores executables below <package>/build/, so it
# finds each one once).
WS := $(ROOT)/.ws
BUILD := $(ROOT)/build
# catkin_make resets the devel space to <ws>/devel unless told otherwise: always pass both.
# parallel jobs of catkin_make: compiling, and rostests (each starts a simulator; more than the
# cores makes the sims crawl past their wall-clock time limits)
JOBS ?= 2
CATKIN_MAKE := catkin_make -j$(JOBS) --build $(BUILD)/catkin -DCATKIN_DEVEL_PREFIX=$(BUILD)/devel \
  -DCMAKE_INSTALL_PREFIX=$(WS)/install
STAMPS := $(ROOT)/.build
OUT ?= $(ROOT)/out
PY := $(VENV)/bin/python3
APT_PACKAGES := $(shell grep -v '^\s*\#' $(ROOT)/apt-packages.txt)
# Run a command inside the built environment (venv first on PATH, catkin workspace sourced).
IN_ENV := source $(ROOT)/env.sh &&
# A master port of our own, so a demo or test never talks to someone else's roscore.
DEMO_PORT ?= 11611

.PHONY: all setup deps venv build install demo test pytest rostests py38-venv py38-test clean distclean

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
	@mkdir -p $(WS)/src $(BUILD)   # build/ first: the source space links it too
	@[ ! -L $(WS)/src/vs_grasping ] || rm $(WS)/src/vs_grasping   # the older layout's single link
	@mkdir -p $(WS)/src/vs_grasping && cd $(WS)/src/vs_grasping && \
	  for f in *; do [ -e "$(ROOT)/$$f" ] || rm -f -- "$$f"; done; \
	  for f in $(ROOT)/*; do ln -sfn "$$f" "$${f##*/}"; done
	@ln -sfn $(ROOT)/test/kinova_msgs $(WS)/src/kinova_msgs   # test-only kinova_msgs (a robot builds kinova-ros's)
	@rm -rf $(WS)/devel $(WS)/build   # strays from a bare catkin_make would shadow build/devel
	@export PATH=$(VENV)/bin:$$PATH && cd $(WS) && $(CATKIN_MAKE) -DCMAKE_BUILD_TYPE=Release -DCATKIN_ENABLE_TESTING=ON -DPYTHON_EXECUTABLE=$(PY) \
	  > $(STAMPS)/catkin_make.log 2>&1 || { tail -n 60 $(STAMPS)/catkin_make.log; echo "catkin_make failed (full log: $(STAMPS)/catkin_make.log)"; exit 1; }
	@echo "== built ($(WS))"

# An install space in .ws/install (catkin_make install: the scripts, launch, config, urdf,
# models, the Python package, servo_node); test/install runs the demo grasp from it. Not under
# build/: the source space links build/, and rospack would find a second vs_grasping there.
install: build
	@export PATH=$(VENV)/bin:$$PATH && cd $(WS) && $(CATKIN_MAKE) -DCMAKE_BUILD_TYPE=Release -DCATKIN_ENABLE_TESTING=ON -DPYTHON_EXECUTABLE=$(PY) install \
	  > $(STAMPS)/catkin_install.log 2>&1 || { tail -n 60 $(STAMPS)/catkin_install.log; echo "catkin_make install failed (full log: $(STAMPS)/catkin_install.log)"; exit 1; }
	@echo "== installed ($(WS)/install)"

# The main job: the simulated robot, headless, grasps a bottle through /grasp_object; prints the
# result and the episode plot's path (launch/demo.launch).
demo: build
	@mkdir -p $(OUT) && rm -f $(OUT)/demo_result.json
	@$(IN_ENV) export ROS_MASTER_URI=http://localhost:$(DEMO_PORT) && \
	  roslaunch -p $(DEMO_PORT) vs_grasping demo.launch out_dir:=$(OUT)
	@python3 -c "import json,sys; r=json.load(open('$(OUT)/demo_result.json')); print('== demo', 'succeeded' if r['success'] else 'FAILED', r); sys.exit(0 if r['success'] else 1)"

# Every test: pytest (ROS-free cores), then gtest + rostest through catkin; one summary line.
# Tests never need a network: ROS on loopback whatever the shell sets (the demo follows env.sh:
# loopback unless ROS_IP / ROS_HOSTNAME are set).
test: build install
	@rm -rf $(BUILD)/catkin/test_results $(STAMPS)/pytest.xml
	@set +e; export ROS_IP=127.0.0.1; unset ROS_HOSTNAME; \
	  $(IN_ENV) cd $(ROOT) && python3 -m pytest -q test --junitxml=$(STAMPS)/pytest.xml; \
	  py_rc=$$?; \
	  $(IN_ENV) cd $(WS) && $(CATKIN_MAKE) run_tests > $(STAMPS)/run_tests.log 2>&1; \
	  $(IN_ENV) python3 $(ROOT)/test/summarize_results.py $(STAMPS)/pytest.xml $(BUILD)/catkin/test_results; \
	  sum_rc=$$?; \
	  [ $$py_rc -eq 0 ] && [ $$sum_rc -eq 0 ]

# Python 3.8 (Ubuntu 20.04 + Noetic's Python): the ROS-free cores and their unit tests under the
# pyenv 3.8 interpreter, in .venv38 with requirements-noetic.txt and the wheels standing in for
# Focal's apt packages (test/py38/requirements.txt). Not in `make test`: on this 2-core machine it
# takes longer than 3 min (README "Ubuntu 20.04 + ROS Noetic" has the timings).
PY38 ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.8*/bin/python3.8))
VENV38 := $(ROOT)/.venv38
# Pure-Python ROS modules that Noetic ships for its Python 3.8 too; Debian 12's are Noetic's
# versions, so .venv38 links them (genpy + the messages vs_grasping's generated code imports).
PY38_ROS_MODULES := genpy genmsg std_msgs geometry_msgs sensor_msgs actionlib_msgs trajectory_msgs \
  visualization_msgs std_srvs rosgraph_msgs image_geometry
# Not run under 3.8, and why (printed by the target; anything else that fails to import fails it):
# - PyKDL: Debian's python3-pykdl is built for Python 3.11 only (Noetic's python3-pykdl has 3.8)
PY38_NEEDS_PYKDL := robot/test_robot.py perception/test_hand_tracker.py perception/test_localizer.py \
  planning/test_collision.py planning/test_grasp_physics.py planning/test_kinematics.py \
  planning/test_motion_planner.py planning/test_object_shape.py planning/test_pregrasp.py \
  planning/test_pregrasp_pipeline.py sim/test_driver.py sim/test_simulator.py sim/test_simulator_base.py planning/test_standing_pose.py \
  training/test_randomisation.py test_result_codes.py robot/test_arm_calibration.py \
  robot/test_model_correction.py planning/test_calibration_poses.py planning/test_arm_motion.py \
  bench/test_calibration_check.py planning/test_tag_view_pose.py
# - octomap-python: no Python 3.8 wheel (its sdist needs a C++14 build and bundled libraries: README)
PY38_NEEDS_OCTOMAP := mapping/test_octomap_core.py mapping/test_support_surface.py \
  planning/test_motion_planner_sim.py planning/test_camera_frame.py
# - rospy (nodes/): Debian's rospy is not linked for 3.8; these tests import nodes
PY38_NEEDS_ROSPY := test_structure.py::test_robot_stack_imports_without_pybullet_or_torch \
  executive/test_grasp_session.py::test_the_shipped_grasp_yaml_fills_both_readers
# - rospy / rosgraph / roslaunch in the whole file (Debian's are not linked for 3.8)
PY38_NEEDS_ROSPY_FILES := test_fault_client_watch.py test_ros_logger.py test_camera_ns_launch.py \
  executive/test_planned_named_pose.py
# - Ray (benchmark --ray): optional, not in requirements-noetic.txt (Ray 2.61 has no 3.8 wheel)
PY38_NEEDS_RAY := bench/test_ray_runner.py
# - cv2.aruco (the wrist-tag detector's tests): the 3.8 venv's opencv-python-headless 4.6 has no
#   aruco module (Debian's python3-opencv and Focal's have it); the apriltag one needs PyKDL too
PY38_NEEDS_ARUCO := perception/test_tag_detector.py perception/test_tag_detector_apriltag.py
# - the network: make test runs it
PY38_ELSEWHERE := test_noetic_install.py

py38-venv: $(STAMPS)/venv38.stamp
$(STAMPS)/venv38.stamp: $(ROOT)/requirements-noetic.txt $(ROOT)/test/py38/requirements.txt
	@[ -n "$(PY38)" ] && [ -x "$(PY38)" ] || { echo "py38: no Python 3.8 interpreter (looked for ~/.pyenv/versions/3.8*/bin/python3.8; pass PY38=/path/to/python3.8)"; exit 1; }
	@mkdir -p $(STAMPS)
	@[ -x $(VENV38)/bin/python3 ] || $(PY38) -m venv $(VENV38)
	$(VENV38)/bin/python3 -m pip install -q --disable-pip-version-check -r $(ROOT)/test/py38/requirements.txt
	@mkdir -p $(VENV38)/ros-noetic && for m in $(PY38_ROS_MODULES); do \
	  [ -d /usr/lib/python3/dist-packages/$$m ] || { echo "py38: /usr/lib/python3/dist-packages/$$m missing (make deps)"; exit 1; }; \
	  ln -sfn /usr/lib/python3/dist-packages/$$m $(VENV38)/ros-noetic/$$m; done
	@printf '%s\n' $(VENV38)/ros-noetic $(BUILD)/devel/lib/python3/dist-packages \
	  > $$($(VENV38)/bin/python3 -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/vs_grasping_noetic.pth
	@touch $@

# (the generated messages come from the catkin build; no .pyc files of 3.8 beside Debian's modules)
py38-test: build py38-venv
	@echo "== py38: $$($(VENV38)/bin/python3 --version); not run under 3.8:"
	@echo "   needs PyKDL:          $(PY38_NEEDS_PYKDL)"
	@echo "   needs octomap-python: $(PY38_NEEDS_OCTOMAP)"
	@echo "   needs rospy:          $(PY38_NEEDS_ROSPY) $(PY38_NEEDS_ROSPY_FILES)"
	@echo "   needs Ray:            $(PY38_NEEDS_RAY)"
	@echo "   needs cv2.aruco:      $(PY38_NEEDS_ARUCO)"
	@echo "   run by make test:     $(PY38_ELSEWHERE)"
	@cd $(ROOT) && start=$$(date +%s) && PYTHONDONTWRITEBYTECODE=1 $(VENV38)/bin/python3 -m pytest -q -rs test/unit \
	  $(foreach f,$(PY38_NEEDS_PYKDL) $(PY38_NEEDS_OCTOMAP) $(PY38_NEEDS_ROSPY_FILES) $(PY38_NEEDS_RAY) $(PY38_NEEDS_ARUCO) $(PY38_ELSEWHERE),--ignore=test/unit/$(f)) \
	  $(foreach t,$(PY38_NEEDS_ROSPY),--deselect=test/unit/$(t)); \
	  rc=$$?; echo "== py38: pytest took $$(( $$(date +%s) - start )) s"; exit $$rc

clean:
	rm -rf $(BUILD) $(STAMPS)/catkin_make.log

distclean:
	rm -rf $(WS) $(BUILD) $(VENV) $(VENV38) $(STAMPS) $(OUT)
