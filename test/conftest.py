"""Shared pytest fixtures: the true robot model, expanded once per test run."""
import pytest

from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.model import load_robot_urdf


@pytest.fixture(scope="session")
def urdf():
    """URDF of the true robot (no calibration errors)."""
    return load_robot_urdf()


@pytest.fixture(scope="module")
def kin(urdf):
    """Kinematics base_link -> hand_tool of the true robot (one per module: KDL solvers keep
    state, so modules do not share one)."""
    return ArmKinematics(urdf, root="base_link", tip="hand_tool")
