"""URDF -> KDL chains (PyKDL; Debian has no kdl_parser_py) and fixed transforms between links.

Poses are 4x4 homogeneous numpy matrices, translation in metres; joint values in rad (revolute,
continuous) or m (prismatic).
"""
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import PyKDL as kdl

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
ROTARY_TYPES = ("revolute", "continuous")


@dataclass(frozen=True)
class JointSpec:
    """One movable URDF joint of a chain: name, URDF type, range (rad or m), speed (rad/s or m/s).

    lower/upper of a continuous joint are NaN here; ArmKinematics gives it a nominal range.
    """
    name: str
    type: str
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class UrdfChain:
    """A KDL chain from `root` to `tip`; `links[i]` is the child link of segment i."""
    chain: kdl.Chain
    root: str
    tip: str
    links: tuple
    joints: tuple


def _floats(text, n, default, what):
    if text is None:
        return list(default)
    values = [float(v) for v in text.split()]
    if len(values) != n:
        raise ValueError("%s: expected %d numbers, got %r" % (what, n, text))
    return values


def _joint_to_segment(joint):
    """KDL segment (named after the child link) and JointSpec (None if fixed) of a URDF joint."""
    name, jtype = joint.get("name"), joint.get("type")
    child = joint.find("child").get("link")
    origin = joint.find("origin")
    xyz = _floats(None if origin is None else origin.get("xyz"), 3, (0, 0, 0), name + " origin xyz")
    rpy = _floats(None if origin is None else origin.get("rpy"), 3, (0, 0, 0), name + " origin rpy")
    f_origin = kdl.Frame(kdl.Rotation.RPY(*rpy), kdl.Vector(*xyz))
    if jtype == "fixed":
        return kdl.Segment(child, kdl.Joint(name, kdl.Joint.Fixed), f_origin), None
    if jtype not in MOVABLE_TYPES:
        raise ValueError("joint %r: type %r is not supported (fixed, revolute, continuous, "
                         "prismatic)" % (name, jtype))
    axis_el = joint.find("axis")
    axis = np.array(_floats(None if axis_el is None else axis_el.get("xyz"), 3, (1, 0, 0),
                            name + " axis"))
    norm = np.linalg.norm(axis)
    if norm < 1e-12:
        raise ValueError("joint %r: zero axis" % name)
    # KDL joints take origin and axis in the parent link's frame (as kdl_parser does).
    axis_parent = f_origin.M * kdl.Vector(*(axis / norm))
    kdl_type = kdl.Joint.TransAxis if jtype == "prismatic" else kdl.Joint.RotAxis
    kjoint = kdl.Joint(name, f_origin.p, axis_parent, kdl_type)
    limit = joint.find("limit")
    if jtype == "continuous":
        lower = upper = math.nan
    else:
        if limit is None or limit.get("lower") is None or limit.get("upper") is None:
            raise ValueError("joint %r: a %s joint needs <limit lower= upper=>" % (name, jtype))
        lower, upper = float(limit.get("lower")), float(limit.get("upper"))
        if not lower < upper:
            raise ValueError("joint %r: limit lower %g is not below upper %g"
                             % (name, lower, upper))
    velocity = math.inf
    if limit is not None and limit.get("velocity") is not None:
        velocity = float(limit.get("velocity"))
    return kdl.Segment(child, kjoint, f_origin), JointSpec(name, jtype, lower, upper, velocity)


def urdf_to_chain(urdf_xml, root, tip):
    """Convert the joints from link `root` to link `tip` of a URDF XML string into a KDL chain.

    Supports fixed, revolute, continuous and prismatic joints with any origin and axis.
    Raises ValueError naming the link that is missing or the link where the path from `tip`
    towards the root ends without reaching `root`.
    """
    robot = ET.fromstring(urdf_xml)
    links = {link.get("name") for link in robot.findall("link")}
    for role, name in (("root", root), ("tip", tip)):
        if name not in links:
            raise ValueError("%s link %r is not in the URDF" % (role, name))
    parent_joint = {j.find("child").get("link"): j for j in robot.findall("joint")}
    path, link = [], tip
    while link != root:
        joint = parent_joint.get(link)
        if joint is None:
            raise ValueError("root link %r is not an ancestor of tip link %r: the path up from "
                             "the tip ends at %r" % (root, tip, link))
        path.append(joint)
        link = joint.find("parent").get("link")
    chain, names, specs = kdl.Chain(), [], []
    for joint in reversed(path):
        segment, spec = _joint_to_segment(joint)
        chain.addSegment(segment)
        names.append(segment.getName())
        if spec is not None:
            specs.append(spec)
    return UrdfChain(chain, root, tip, tuple(names), tuple(specs))


def frame_to_matrix(frame):
    """4x4 numpy matrix of a KDL Frame."""
    t = np.eye(4)
    for i in range(3):
        for j in range(3):
            t[i, j] = frame.M[i, j]
        t[i, 3] = frame.p[i]
    return t


def matrix_to_frame(t):
    """KDL Frame of a 4x4 matrix (its rotation block must be orthonormal)."""
    t = np.asarray(t, dtype=float)
    return kdl.Frame(kdl.Rotation(*t[:3, :3].ravel()), kdl.Vector(*t[:3, 3]))


def fixed_transform(urdf_xml, root, tip, rigid=False):
    """Pose of link `tip` in link `root` (4x4, m) with every movable joint between them at 0.
    rigid: raise ValueError if a joint between them moves (e.g. a tag bundle must be rigid)."""
    chain = urdf_to_chain(urdf_xml, root, tip)
    if rigid and chain.joints:
        raise ValueError("%s -> %s is not rigid: joints %s move"
                         % (root, tip, [j.name for j in chain.joints]))
    frame = kdl.Frame()
    kdl.ChainFkSolverPos_recursive(chain.chain).JntToCart(
        kdl.JntArray(chain.chain.getNrOfJoints()), frame)
    return frame_to_matrix(frame)
