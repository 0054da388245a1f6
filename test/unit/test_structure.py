"""The package's floors: what runs on the robot imports without pybullet (and torch), and no module
outside nodes/ talks ROS."""
import ast
import os
import subprocess
import sys

import vs_grasping

SRC = os.path.join(vs_grasping.PACKAGE_ROOT, "src", "vs_grasping")
ROS_MODULES = ("rospy", "rosgraph", "actionlib", "tf2_ros", "message_filters")
ROBOT_STACK_NODES = ("grasp_manager", "pregrasp_planner", "object_localizer", "marker_tracker",
                     "octomap_builder", "manipulation", "kinova_adapter", "calibrate_arm_mount")
ROBOT_CORES = ("robot", "perception", "mapping", "planning", "executive")


def modules_under(package):
    for dirpath, _, files in os.walk(os.path.join(SRC, package)):
        for f in sorted(files):
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(dirpath, f), os.path.dirname(SRC))[:-3]
                yield rel.replace(os.sep, ".").replace(".__init__", "")


def imported_roots(path):
    tree = ast.parse(open(path).read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0]


def test_robot_stack_imports_without_pybullet_or_torch():
    modules = ["vs_grasping.nodes." + n for n in ROBOT_STACK_NODES]
    for package in ROBOT_CORES:
        modules += list(modules_under(package))
    assert len(modules) > 20
    code = ("import sys, importlib\n"
            "sys.modules['pybullet'] = None\nsys.modules['torch'] = None\n"
            "failed = []\n"
            "for m in %r:\n"
            "    try:\n        importlib.import_module(m)\n"
            "    except Exception as e:\n        failed.append('%%s: %%r' %% (m, e))\n"
            "print('\\n'.join(failed)); sys.exit(1 if failed else 0)\n" % modules)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_no_ros_outside_nodes():
    offenders = []
    for dirpath, _, files in os.walk(SRC):
        if os.path.relpath(dirpath, SRC).split(os.sep)[0] == "nodes":
            continue
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(dirpath, f)
                bad = sorted(set(imported_roots(path)) & set(ROS_MODULES))
                if bad:
                    offenders.append("%s: %s" % (os.path.relpath(path, SRC), ", ".join(bad)))
    assert not offenders, offenders


def test_only_the_simulators_users_import_it():
    """vs_grasping.sim is imported by the bridge, training data generation, the simulator
    benches and the benchmark's scoring side, never by what runs on the robot."""
    users = []
    for dirpath, _, files in os.walk(SRC):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(dirpath, f)
                text = open(path).read()
                if "vs_grasping.sim" in text:
                    users.append(os.path.relpath(path, SRC))
    simulator_side = ("sim", "training", "bench")
    others = [u for u in users if u.split(os.sep)[0] not in simulator_side
              and u != os.path.join("nodes", "pybullet_bridge.py")]
    assert not others, others
    assert os.path.join("nodes", "pybullet_bridge.py") in users    # the check sees the bridge
