"""Calibration wrist poses (planning/calibration_poses.py, no ROS master): around 'ready' with
the head panned to the hand, every pose collision-free, above the height limit, a tag plate
facing the camera, rotations spread (the solver needs several axes), the same plan every time;
and the command's argument checks."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vs_grasping.nodes.calibrate_arm_mount import parse_args
from vs_grasping.planning.calibration_poses import plan_calibration_poses
from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.pregrasp import PregraspConfig, PregraspSelector
from vs_grasping.robot import arm_calibration as cal
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.poses import load_named_poses

READY = np.asarray(load_named_poses()["ready"], float)


@pytest.fixture(scope="module")
def selector(urdf):
    return PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(),
                            checker=ArmCollisionChecker(urdf))


def test_poses_qualify_and_spread(selector):
    pan = selector.head.pan_towards(selector.kin.fk(READY)[:3, 3], 0.0)
    plan = plan_calibration_poses(selector, READY, 12, pan, 0.85)
    assert len(plan.poses) == 12, plan.message
    for q in plan.poses:
        assert selector.kin.within_limits(q) and selector.checker.is_valid(q)
        assert selector.kin.fk(q)[2, 3] >= 0.85
        assert selector.tag_visibility(q, pan)[0] >= 0
    # rotations about more than one axis: what the solver calls non-degenerate
    hands = np.array([selector.kin.fk(q) for q in plan.poses])
    assert cal._rotation_spread(hands) > 0.2
    again = plan_calibration_poses(selector, READY, 12, pan, 0.85)
    np.testing.assert_array_equal(np.array(again.poses), np.array(plan.poses))
    # a height nothing reaches: no pose, and the message says why
    none = plan_calibration_poses(selector, READY, 12, pan, 3.0, draws=50)
    assert none.poses == [] and "hand_low: " in none.message


def test_average_pose_and_arguments():
    a = cal.transform([0.0, 0.0, 0.1], [0.1, 0.0, 0.0])
    b = cal.transform([0.0, 0.0, 0.3], [0.3, 0.0, 0.0])
    mean = cal.average_pose([a, b, a])
    np.testing.assert_allclose(mean[:3, 3], [0.1, 0.0, 0.0])
    angle = Rotation.from_matrix(mean[:3, :3]).as_rotvec()[2]
    assert 0.1 < angle < 0.3
    assert parse_args(["--poses", "8", "--execute"]).execute
    with pytest.raises(SystemExit):
        parse_args(["--poses", "3"])
