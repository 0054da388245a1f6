"""The head camera's optical frame as a parameter (issue 15): HeadModel follows the frame it is
given and refuses one that does not hang from the head pan joint; pregrasp_planner's and
grasp_manager's ~camera_frame are validated by name."""
import numpy as np
import pytest

from vs_grasping.params import fill_dataclass
from vs_grasping.planning.params import PregraspPlannerParams
from vs_grasping.planning.pregrasp import HeadModel
from vs_grasping.robot.model import load_robot_urdf

URDF = load_robot_urdf()


def test_the_head_model_follows_the_frame_it_is_given():
    optical, body = HeadModel(URDF), HeadModel(URDF, "camera_link")
    assert optical.kin.tip == "camera_rgb_optical_frame"
    for pan in (-0.6, 0.0, 0.4):
        a, b = optical.camera_pose(pan), body.camera_pose(pan)
        # the optical frame: z forward, x right; camera_link: x forward (REP 103 / 105)
        np.testing.assert_allclose(a[:3, 2], b[:3, 0], atol=1e-9)
        assert np.allclose(a[:3, 3], b[:3, 3], atol=0.05)
    assert optical.pan_towards([1.0, 0.5, 0.8]) == body.pan_towards([1.0, 0.5, 0.8])


@pytest.mark.parametrize("frame, says", [("hand_tool", "moves with j2s6s300_joint_1"),
                                         ("base_link", "no joint"),
                                         ("head_camera_optical", "not in the URDF")])
def test_a_frame_that_is_not_the_head_cameras_is_refused(frame, says):
    with pytest.raises(ValueError, match=says):
        HeadModel(URDF, frame)


@pytest.mark.parametrize("bad", ["", "/camera_rgb_optical_frame", "camera rgb", 3])
def test_the_nodes_camera_frame_must_be_a_tf_frame_name(bad):
    from vs_grasping.nodes.grasp_manager import GraspManagerParams
    with pytest.raises(ValueError, match="camera_frame"):
        fill_dataclass(PregraspPlannerParams, {"camera_frame": bad})
    with pytest.raises(ValueError, match="camera_frame"):
        fill_dataclass(GraspManagerParams, {"camera_frame": bad})
    assert fill_dataclass(PregraspPlannerParams, {"camera_frame": "head_optical"}).camera_frame \
        == "head_optical"
