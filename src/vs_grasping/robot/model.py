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


def load_robot_urdf(arm_mount_error="0 0 0 0 0 0", camera_mount_error="0 0 0 0 0 0",
                    xacro_file=ROBOT_XACRO, **extra_args):
    """Expand the robot's xacro into a URDF XML string.

    arm_mount_error: "x y z roll pitch yaw" (m, rad; string or 6 numbers), the believed arm root
        moved by this offset in base_link axes (zeros = the true robot).
    camera_mount_error: same, applied in head_pan_link axes before the camera mount.
    xacro_file: top-level xacro (default: urdf/mbot_kinova.urdf.xacro of this package).
    extra_args: further xacro args as strings (e.g. arm_mount_xyz="0.06 -0.15 0.76").
    Raises ValueError for malformed errors, xacro.XacroException for xacro failures.
    Not thread-safe: xacro keeps module-level state while it expands a document.
    """
    import xacro  # deferred: only model loading needs it

    mappings = {"arm_mount_error": format_pose_error(arm_mount_error, "arm_mount_error"),
                "camera_mount_error": format_pose_error(camera_mount_error, "camera_mount_error")}
    mappings.update({str(k): str(v) for k, v in extra_args.items()})
    with open(xacro_file) as f:
        text = f.read().replace(_FIND_SELF, PACKAGE_ROOT)
    xacro.restore_filestack([xacro_file])  # relative includes and error messages use the file
    doc = xacro.parse(text, xacro_file)
    xacro.process_doc(doc, mappings=mappings)
    return doc.toprettyxml(indent="  ")
