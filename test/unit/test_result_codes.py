"""Result codes have one source, the .srv/.msg files: every code the Python side can return or
interprets exists there with the same name and value (the files parsed here, not the generated
classes, which could be stale)."""
import os
import re

import pytest

from vs_grasping import PACKAGE_ROOT
from vs_grasping.executive import grasp_states as gs
from vs_grasping.planning import motion_planner, pregrasp

SRC = os.path.join(PACKAGE_ROOT, "src", "vs_grasping")
CONSTANT = re.compile(r"^\s*int8\s+([A-Z][A-Z0-9_]*)\s*=\s*(-?\d+)")


def constants(relpath, part=None):
    """{name: value} of the int8 constants of a .msg, or of a .srv's request (part 0) or
    response (part 1)."""
    with open(os.path.join(PACKAGE_ROOT, relpath)) as f:
        text = f.read()
    if part is not None:
        text = text.split("\n---")[part]
    out = {}
    for line in text.splitlines():
        m = CONSTANT.match(line)
        if m:
            out[m.group(1)] = int(m.group(2))
    assert out, "no constants in %s" % relpath
    return out


GRASP = constants("srv/GraspObject.srv", part=1)
PLANNING = constants("msg/PlanningStatus.msg")
SERVO = constants("msg/ServoStatus.msg")
SIM = constants("msg/SimStatus.msg")


def names_used(message, *packages):
    """Constant names `message`.NAME referred to in the sources of the given sub-packages."""
    used = set()
    pattern = re.compile(r"\b%s\.([A-Z][A-Z0-9_]*)\b" % message)
    for package in packages:
        for dirpath, _, files in os.walk(os.path.join(SRC, package)):
            for f in files:
                if f.endswith(".py"):
                    with open(os.path.join(dirpath, f)) as fh:
                        used |= set(pattern.findall(fh.read()))
    return used


def test_grasp_codes_are_the_services():
    assert gs.CODE_NAMES == {v: k for k, v in GRASP.items()}
    for name in GRASP:
        assert getattr(gs, name) == GRASP[name], name
    assert set(gs.OUTCOME_CODES.values()) <= set(GRASP.values())


def test_the_first_ten_grasp_failures_are_the_servos():
    """srv/GraspObject.srv: 'the first ten failures are shared with vs_grasping/ServoStatus'."""
    shared = {k: v for k, v in GRASP.items() if -10 <= v <= 0}
    assert len(shared) == 11
    for name, value in shared.items():
        assert SERVO.get(name) == value, name


@pytest.mark.parametrize("message, table, packages", [
    ("PlanningStatus", PLANNING, ("planning", "executive", "nodes")),
    ("ServoStatus", SERVO, ("executive", "nodes")),
    ("SimStatus", SIM, ("sim", "nodes")),
])
def test_every_status_name_used_exists(message, table, packages):
    used = names_used(message, *packages)
    assert used, "no %s constants found in the sources" % message
    assert used <= set(table), sorted(used - set(table))


def test_the_planning_modules_codes_are_planning_statuses():
    for module, names in ((motion_planner, ("SUCCESS", "PLANNING_FAILED")),
                          (pregrasp, ("SUCCESS", "NO_PREGRASP"))):
        for name in names:
            assert getattr(module, name) == PLANNING[name], (module.__name__, name)


def test_the_generated_classes_match_the_files():
    """A stale build (a renumbered code not regenerated) would make the Python side disagree."""
    from vs_grasping.msg import PlanningStatus, ServoStatus, SimStatus
    from vs_grasping.srv import GraspObjectResponse
    for cls, table in ((GraspObjectResponse, GRASP), (PlanningStatus, PLANNING),
                       (ServoStatus, SERVO), (SimStatus, SIM)):
        generated = {k: v for k, v in vars(cls).items() if k.isupper() and isinstance(v, int)}
        assert generated == table, cls.__name__
