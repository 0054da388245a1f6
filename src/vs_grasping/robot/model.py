"""The robot model (URDF) of the package, expanded from urdf/mbot_kinova.urdf.xacro without ROS.

Used by the kinematics core, the planner and the simulator, so that all of them read the same
model from the same source tree (`vs_grasping.PACKAGE_ROOT`) whether or not a ROS environment is
sourced.

How `$(find vs_grasping)` is resolved: the top-level xacro file is read as text and every
`$(find vs_grasping)` in it is replaced by `PACKAGE_ROOT` before xacro sees it; xacro then
expands the document through its Python API (`xacro.parse` + `xacro.process_doc`) with the
include stack set to the real file path. This does not depend on ROS_PACKAGE_PATH, on rospack's
per-process cache or on a catkin install space, and never loads a different copy of the package.
Included files must therefore reach their own includes by relative paths (xacro resolves those
against the including file), or use `$(find vs_grasping)` only if a ROS environment that finds
the package is sourced.
"""
import math
import os
import sys

import yaml

from vs_grasping import PACKAGE_ROOT

ROBOT_XACRO = os.path.join(PACKAGE_ROOT, "urdf", "mbot_kinova.urdf.xacro")
"""Path of the robot's top-level xacro file."""

_FIND_SELF = "$(find vs_grasping)"

def format_pose_error(value, name="pose error"):
    """Return `value` as the xacro string "x y z roll pitch yaw" (m, rad).

    `value` is either such a string (whitespace separated) or a sequence of 6 numbers.
    Raises ValueError (naming `name`) unless it holds exactly 6 finite numbers.
    """
    parts = value.split() if isinstance(value, str) else list(value)
    try:
        numbers = [float(p) for p in parts]
    except (TypeError, ValueError):
        raise ValueError("%s must be 6 numbers 'x y z roll pitch yaw' (m, rad), got %r"
                         % (name, value)) from None
    if len(numbers) != 6 or not all(math.isfinite(v) for v in numbers):
        raise ValueError("%s must be 6 finite numbers 'x y z roll pitch yaw' (m, rad), got %r"
                         % (name, value))
    return " ".join(repr(v) for v in numbers)


def read_arm_mount_correction(path: str) -> str:
    """The "x y z roll pitch yaw" correction of a `calibrate_arm_mount --out` YAML (key
    arm_mount_correction: a string or 6 numbers). Raises ValueError naming the file."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as e:
        raise ValueError("arm_mount_correction file %s: %s" % (path, e)) from None
    if not isinstance(data, dict) or "arm_mount_correction" not in data:
        raise ValueError("arm_mount_correction file %s: no key arm_mount_correction (a YAML "
                         "written by calibrate_arm_mount --out)" % path)
    return format_pose_error(data["arm_mount_correction"], "%s: arm_mount_correction" % path)


def load_robot_urdf(arm_mount_error="0 0 0 0 0 0", camera_mount_error="0 0 0 0 0 0",
                    xacro_file=ROBOT_XACRO, arm_mount_correction="", **extra_args):
    """Expand the robot's xacro into a URDF XML string.

    arm_mount_error: "x y z roll pitch yaw" (m, rad; string or 6 numbers), the believed arm root
        moved by this offset in base_link axes (zeros = the true robot).
    camera_mount_error: same, applied in head_pan_link axes before the camera mount.
    arm_mount_correction: "" (none) or "x y z roll pitch yaw" (string or 6 numbers), the
        calibration's correction in base_link axes in front of the arm mount (and its error).
    xacro_file: top-level xacro (default: urdf/mbot_kinova.urdf.xacro of this package).
    extra_args: further xacro args as strings (e.g. arm_mount_xyz="0.06 -0.15 0.76").
    Raises ValueError for malformed errors, xacro.XacroException for xacro failures.
    Not thread-safe: xacro keeps module-level state while it expands a document.
    """
    import xacro  # deferred: only model loading needs it

    mappings = {"arm_mount_error": format_pose_error(arm_mount_error, "arm_mount_error"),
                "camera_mount_error": format_pose_error(camera_mount_error, "camera_mount_error")}
    if (arm_mount_correction if isinstance(arm_mount_correction, str) else True) != "":
        mappings["arm_mount_correction"] = format_pose_error(arm_mount_correction,
                                                             "arm_mount_correction")
    mappings.update({str(k): str(v) for k, v in extra_args.items()})
    with open(xacro_file) as f:
        text = f.read().replace(_FIND_SELF, PACKAGE_ROOT)
    xacro.restore_filestack([xacro_file])  # relative includes and error messages use the file
    doc = xacro.parse(text, xacro_file)
    xacro.process_doc(doc, mappings=mappings)
    return doc.toprettyxml(indent="  ")


def main(argv=None) -> int:
    """`robot_description NAME:=VALUE ...`: the URDF on stdout, for a launch file's
    `<param command=...>`. Names: arm_mount_error, camera_mount_error (pose strings),
    arm_mount_correction (a calibrate_arm_mount YAML; empty = none), and any other xacro arg.
    Exit status 2 with the reason on stderr for a bad argument or file."""
    kwargs = {}
    for a in (sys.argv[1:] if argv is None else argv):
        name, sep, value = a.partition(":=")
        if not sep or not name:
            sys.stderr.write("robot_description: expected NAME:=VALUE, got %r\n" % a)
            return 2
        kwargs[name] = value
    try:
        path = kwargs.pop("arm_mount_correction", "")
        kwargs["arm_mount_correction"] = read_arm_mount_correction(path) if path else ""
        sys.stdout.write(load_robot_urdf(**kwargs))
    except ValueError as e:
        sys.stderr.write("robot_description: %s\n" % e)
        return 2
    return 0
