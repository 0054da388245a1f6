"""The tag_view arm pose (config/arm_poses.yaml) that SHOW_TAGS moves the hand to when no
pregrasp showed the wrist tags: a whole tag plate must be in view from the head's pan towards
the believed hand even when the arm is up to 10 cm or 10 deg away from the model (the online
correction is measured there), and the hand must stand clear above the table."""
import numpy as np
import pytest

from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.params import PregraspPlannerParams
from vs_grasping.planning.pregrasp import HeadModel, PregraspSelector
from vs_grasping.robot.arm_calibration import matrix_from_pose6, urdf_with_arm_correction
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.robot.model import load_robot_urdf
from vs_grasping.robot.poses import load_named_poses

URDF = load_robot_urdf()
PARAMS = PregraspPlannerParams()
Q = np.asarray(load_named_poses()["tag_view"], float)
ERRORS = [[0.10, 0, 0, 0, 0, 0], [-0.10, 0, 0, 0, 0, 0], [0, 0.10, 0, 0, 0, 0],
          [0, -0.10, 0, 0, 0, 0], [0, 0, 0.10, 0, 0, 0], [0, 0, -0.10, 0, 0, 0],
          [0, 0, 0, 0, 0, np.radians(10)], [0, 0, 0, 0, 0, -np.radians(10)],
          [0.07, -0.05, 0.05, 0, 0, 0.1]]


def selector(urdf):
    return PregraspSelector(urdf, CameraIntrinsics(), PARAMS.pregrasp,
                            ArmCollisionChecker(urdf, PARAMS.collision))


BELIEVED = selector(URDF)
PAN = HeadModel(URDF).pan_towards(BELIEVED.kin.fk(Q)[:3, 3], 0.0)   # SHOW_TAGS' first look


def test_tag_view_is_free_and_clear_of_the_table():
    assert BELIEVED.checker.is_valid(Q)
    assert BELIEVED.kin.fk(Q)[2, 3] > PARAMS.pregrasp.table_height + 0.2
    assert BELIEVED.tag_visibility(Q, PAN)[0] >= 0


@pytest.mark.parametrize("error", ERRORS)
def test_the_tags_stay_in_view_with_the_arm_off(error):
    real = selector(urdf_with_arm_correction(URDF, matrix_from_pose6(error)))
    moved = np.linalg.norm(real.kin.fk(Q)[:3, 3] - BELIEVED.kin.fk(Q)[:3, 3])
    assert moved > 0.05
    tag, facing = real.tag_visibility(Q, PAN)
    assert tag >= 0, "no tag plate in view with the arm moved by %s" % error
