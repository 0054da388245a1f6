"""vs_grasping: eye-to-hand visual-servoing grasping for a Kinova j2s6s300 on an MBot-like robot.

Sub-packages, lowest floor first: `robot` (the robot as data), then the ROS-free cores
`perception`, `mapping`, `planning`, `executive`, the simulator `sim`, `training` and `bench`;
only `nodes` imports rospy (README: Layout).
"""
import os as _os


def _is_package_root(root):
    return _os.path.isfile(_os.path.join(root, "package.xml")) and _os.path.isdir(
        _os.path.join(root, "urdf"))


def _package_root():
    # In a catkin devel space this file is exec'd from a relay whose __file__ is in devel/, so
    # look along __path__ (which includes the source tree) for the package.xml of vs_grasping.
    here = [_os.path.dirname(__file__)]
    for entry in list(globals().get("__path__", [])) + here:
        root = _os.path.abspath(_os.path.join(entry, "..", ".."))
        if _is_package_root(root):
            return root
    # An install space (catkin_make install): the package's share/ beside lib/python3/...;
    # then wherever catkin's ROS_PACKAGE_PATH finds it.
    for entry in here:
        prefix = _os.path.abspath(_os.path.join(entry, "..", "..", "..", ".."))
        root = _os.path.join(prefix, "share", "vs_grasping")
        if _is_package_root(root):
            return root
    try:
        import rospkg
        root = rospkg.RosPack().get_path("vs_grasping")
        if _is_package_root(root):
            return root
    except Exception:                    # noqa: BLE001 (rospkg missing or the package unknown)
        pass
    raise ImportError("vs_grasping: cannot find the package (package.xml, urdf/): neither a "
                      "source tree, an install space's share/vs_grasping nor ROS_PACKAGE_PATH")


PACKAGE_ROOT = _package_root()
"""Root of the package's resources (urdf/, config/, models/, launch/): the source tree, or an
install space's share/vs_grasping."""
