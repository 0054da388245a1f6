"""The install space (issue 15): `make install` (catkin_make install into .ws/install, which
`make test` runs first) holds everything a robot needs, found without the source tree, and the
demo grasp runs from it.

The shell here starts from an empty environment and sources only build/install/setup.bash, with
the package's venv on PATH for the interpreter (on Noetic, the system Python), so neither the
source tree, the devel space nor env.sh can be reached.
"""
import glob
import json
import os
import subprocess

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
INSTALL = os.path.join(ROOT, ".ws", "install")
SHARE = os.path.join(INSTALL, "share", "vs_grasping")
PORT = 11613                     # a master of this test's own (make demo uses 11611)


def in_install_space(command, timeout=120.0, cwd=None):
    """`command` in bash with only the install space sourced; (exit code, stdout+stderr)."""
    env = {"HOME": os.environ.get("HOME", "/root"), "LANG": "C.UTF-8",
           "PATH": "%s:/usr/local/bin:/usr/bin:/bin" % os.path.join(ROOT, ".venv", "bin"),
           "ROS_IP": "127.0.0.1", "ROS_MASTER_URI": "http://localhost:%d" % PORT,
           "ROS_HOME": os.path.join(cwd or "/tmp", "ros_home")}
    p = subprocess.run(["bash", "-c", "source %s/setup.bash && %s" % (INSTALL, command)],
                       env=env, cwd=cwd or "/", stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, timeout=timeout)
    return p.returncode, p.stdout


@pytest.fixture(scope="module", autouse=True)
def installed():
    assert os.path.isfile(os.path.join(INSTALL, "setup.bash")), \
        "no install space in %s: run `make install` (make test does)" % INSTALL


def test_every_script_resource_and_module_is_installed_as_files():
    scripts = sorted(os.listdir(os.path.join(ROOT, "scripts")))
    installed = set(os.listdir(os.path.join(INSTALL, "lib", "vs_grasping")))
    assert set(scripts) <= installed and "servo_node" in installed
    for folder in ("launch", "config", "urdf", "models"):
        here = {os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, folder, "**"),
                                                             recursive=True)
                if os.path.isfile(p)}
        there = {os.path.relpath(p, SHARE) for p in glob.glob(os.path.join(SHARE, folder, "**"),
                                                              recursive=True)
                 if os.path.isfile(p)}
        assert here <= there, "%s: not installed: %s" % (folder, sorted(here - there)[:5])
    links = [p for p in glob.glob(os.path.join(INSTALL, "**"), recursive=True)
             if os.path.islink(p) and os.path.realpath(p).startswith(ROOT + os.sep)
             and not os.path.realpath(p).startswith(INSTALL)]
    assert not links, "links back into the source tree: %s" % links[:5]


def test_resources_are_found_in_the_install_space_not_the_source_tree():
    code, out = in_install_space(
        "rospack find vs_grasping && python3 -c 'import vs_grasping, vs_grasping.msg; "
        "print(vs_grasping.__file__); print(vs_grasping.PACKAGE_ROOT)' && "
        "rosrun vs_grasping robot_description | grep -c '<robot '")
    assert code == 0, out
    lines = out.splitlines()
    assert lines[0] == SHARE and lines[2] == SHARE, out
    assert lines[1].startswith(os.path.join(INSTALL, "lib")), out
    assert lines[3] == "1" and "find: File system loop" not in out, out


def test_the_demo_grasp_runs_from_the_install_space(tmp_path):
    code, out = in_install_space(
        "roslaunch -p %d vs_grasping demo.launch out_dir:=%s" % (PORT, tmp_path),
        timeout=900.0, cwd=str(tmp_path))
    result = tmp_path / "demo_result.json"
    assert result.is_file(), out[-3000:]
    r = json.loads(result.read_text())
    assert r["success"], (r, out[-3000:])
    assert code == 0, out[-3000:]
    assert ROOT + "/src" not in out and ROOT + "/launch" not in out   # nothing ran from source
