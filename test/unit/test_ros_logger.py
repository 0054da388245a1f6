"""nodes.ros_io.RosLogger (no master: rospy's log calls only format and hand on): the
logging.Logger calls the ROS-free cores make, exc_info included (the state machine logs a
state's exception with it; a TypeError there turned the real failure into a second one)."""
import rospy

from vs_grasping.nodes.ros_io import RosLogger


def test_error_with_exc_info_appends_the_traceback(monkeypatch):
    lines = []
    monkeypatch.setattr(rospy, "logerr", lines.append)
    log = RosLogger("grasp_manager")
    try:
        raise ValueError("the state's own failure")
    except ValueError:
        log.error("state %s raised", "VISUAL_SERVO", exc_info=True)
        log.exception("again")
    log.error("plain %d", 3)
    assert lines[0].startswith("grasp_manager: state VISUAL_SERVO raised\nTraceback")
    assert "ValueError: the state's own failure" in lines[0]
    assert lines[1].startswith("grasp_manager: again\nTraceback")
    assert lines[2] == "grasp_manager: plain 3"
