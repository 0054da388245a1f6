"""vs_grasping: eye-to-hand visual-servoing grasping for a Kinova j2s6s300 on an MBot-like robot.

Sub-packages, lowest floor first: `robot` (the robot as data), then the ROS-free cores
`perception`, `mapping`, `planning`, `executive`, the simulator `sim`, `training` and `bench`;
only `nodes` imports rospy (README: Layout).
"""
import os as _os


def _package_root():
    # In a catkin devel space this file is exec'd from a relay whose __file__ is in devel/, so
    # look along __path__ (which includes the source tree) for the package.xml of vs_grasping.
    for entry in list(globals().get("__path__", [])) + [_os.path.dirname(__file__)]:
        root = _os.path.abspath(_os.path.join(entry, "..", ".."))
        if _os.path.isfile(_os.path.join(root, "package.xml")) and _os.path.isdir(
                _os.path.join(root, "urdf")):
            return root
    raise ImportError("vs_grasping: cannot find the package source tree (package.xml, urdf/)")


PACKAGE_ROOT = _package_root()
"""Root of the package's source tree (holds urdf/, config/, models/)."""
