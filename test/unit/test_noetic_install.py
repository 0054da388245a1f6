"""Ubuntu 20.04 + Noetic install: every pin of requirements-noetic.txt has a Python 3.8 manylinux
wheel on the package index (README "Ubuntu 20.04 + ROS Noetic").

Needs the package index (pypi.org, or PIP_INDEX_URL): when it cannot be reached the test FAILS
and says so; it never skips. The wheels are kept in .build/noetic-wheels, so a later run only asks
the index again (seconds)."""
import os
import re
import subprocess
import sys

import vs_grasping

# the checkout itself (PACKAGE_ROOT may be the catkin source space's folder of links to it)
ROOT = os.path.dirname(os.path.realpath(os.path.join(vs_grasping.PACKAGE_ROOT, "package.xml")))
REQUIREMENTS = os.path.join(ROOT, "requirements-noetic.txt")
CACHE = os.path.join(ROOT, ".build", "noetic-wheels")
# what pip prints when the index cannot be reached (as opposed to "no such wheel")
UNREACHABLE = re.compile(r"NewConnectionError|Failed to establish|Temporary failure in name "
                         r"resolution|ConnectTimeout|ReadTimeout|Max retries exceeded|SSLError|"
                         r"ProxyError|Network is unreachable|Connection refused")


def pins():
    out = []
    for line in open(REQUIREMENTS):
        line = line.split("#", 1)[0].strip()
        if line:
            out.append(line)
    return out


def test_every_requirement_is_an_exact_pin():
    assert pins(), "requirements-noetic.txt lists no package"
    loose = [p for p in pins() if not re.fullmatch(r"[A-Za-z0-9_.-]+==[A-Za-z0-9_.+-]+", p)]
    assert not loose, "requirements-noetic.txt: pin exact versions (name==version): %s" % loose


def test_requirements_resolve_to_python38_manylinux_wheels():
    os.makedirs(CACHE, exist_ok=True)
    env = dict(os.environ)
    index = env.get("PIP_INDEX_URL", "https://pypi.org/simple")
    # --isolated: this machine's pip config (local wheel folders and mirrors) must not stand in
    # for the index a Noetic user installs from
    cmd = [sys.executable, "-m", "pip", "download", "--isolated", "--disable-pip-version-check",
           "--index-url", index, "--timeout", "20", "--retries", "1", "--only-binary=:all:",
           "--python-version", "3.8", "--platform", "manylinux2014_x86_64", "--no-deps",
           "-d", CACHE, "-r", REQUIREMENTS]
    try:
        run = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             universal_newlines=True, timeout=900, env=env)
    except subprocess.TimeoutExpired:
        raise AssertionError("pip download from %s took more than 900 s (network too slow?): %s"
                             % (index, " ".join(cmd)))
    tail = "\n".join(run.stdout.strip().splitlines()[-12:])
    if run.returncode != 0 and UNREACHABLE.search(run.stdout):
        raise AssertionError("cannot reach the package index %s, so the Python 3.8 wheels of "
                             "requirements-noetic.txt are not checked (this test needs the "
                             "network; set PIP_INDEX_URL for a mirror):\n%s" % (index, tail))
    assert run.returncode == 0, (
        "requirements-noetic.txt does not resolve to Python 3.8 manylinux2014 wheels:\n%s" % tail)
    wheels = os.listdir(CACHE)
    for pin in pins():
        name, version = pin.split("==")
        stem = "%s-%s-" % (re.sub(r"[-_.]+", "_", name).lower(), version)
        found = [w for w in wheels if w.lower().startswith(stem)]
        assert any("cp38" in w or "-py3-none-" in w or "abi3" in w for w in found), (
            "no Python 3.8 wheel of %s in %s (found: %s)" % (pin, CACHE, found))
