"""Shared pytest fixtures: the true robot model, expanded once per test run."""
import pytest


@pytest.fixture(scope="session")
def urdf():
    """URDF of the true robot (no calibration errors)."""
    from vs_grasping.robot.model import load_robot_urdf
    return load_robot_urdf()


@pytest.fixture(scope="module")
def kin(urdf):
    """Kinematics base_link -> hand_tool of the true robot (one per module: KDL solvers keep
    state, so modules do not share one)."""
    # imported here, not at the top: the Python 3.8 run (make py38-test) has no PyKDL, and
    # its ROS-free tests must collect without it
    from vs_grasping.planning.kinematics import ArmKinematics
    return ArmKinematics(urdf, root="base_link", tip="hand_tool")
