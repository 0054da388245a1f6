"""RosGraspRobot.go_to_named_pose (nodes/grasp_robot.py, issue 15): the move to a named pose is
pregrasp_planner's planned move_to_joints, with the online arm correction in force; when the
planner cannot answer (no map, no path, a refused request, no server, no result) the straight
joint move is made instead, with a warning; a planned move that was made and stopped short is
reported, not repeated straight. The action client and the arm are fakes: no ROS master."""
import numpy as np
import pytest

from vs_grasping.executive.state_machine import Preempted
from vs_grasping.msg import MoveToJointsResult, PlanningStatus
from vs_grasping.nodes.grasp_robot import RosGraspRobot
from vs_grasping.nodes.ros_io import pose_to_matrix


class FakeMover:
    def __init__(self, code=None, message="", up=True):
        self.code, self.message, self.up = code, message, up
        self.goals, self.cancelled = [], 0

    def wait_for_server(self, timeout):
        return self.up

    def send_goal(self, goal):
        self.goals.append(goal)

    def get_result(self):
        if self.code is None:
            return None
        return MoveToJointsResult(status=PlanningStatus(code=self.code, message=self.message))

    def cancel_all_goals(self):
        self.cancelled += 1


class Straight:
    def __init__(self):
        self.moves = []

    def go_to_pose(self, name, preempted=None):
        self.moves.append(name)
        return type("Out", (), dict(success=True, message="reached", positions=()))()

    def stop(self):
        pass


class Log:
    def __init__(self):
        self.warnings, self.infos = [], []

    def warning(self, msg, *args):
        self.warnings.append(msg % args)

    def info(self, msg, *args):
        self.infos.append(msg % args)


class Ctx:
    def __init__(self, preempt=False):
        self.preempt = preempt

    def preempt_requested(self):
        return self.preempt


def robot(mover, correction=None, wait_says=""):
    r = RosGraspRobot.__new__(RosGraspRobot)       # no rospy: only what the move touches
    r.joint_mover, r.arm, r.log, r.action_timeout = mover, Straight(), Log(), 60.0
    r.arm_correction = correction
    r._wait = lambda client, ctx, limit: wait_says
    r.stop_arm = lambda: setattr(r, "stopped", True)
    return r


def test_a_planned_move_is_sent_and_its_outcome_returned():
    mover = FakeMover(PlanningStatus.SUCCESS, "moved to 'resting': RRT-Connect path")
    r = robot(mover)
    out = r.go_to_named_pose("resting", Ctx())
    assert out.success and "RRT-Connect" in out.message
    assert [g.pose_name for g in mover.goals] == ["resting"] and not mover.goals[0].correct_arm
    assert r.arm.moves == [] and r.log.warnings == []


def test_the_online_correction_goes_with_the_goal():
    c = np.eye(4)
    c[:3, 3] = [0.1, 0.0, 0.05]
    mover = FakeMover(PlanningStatus.SUCCESS, "moved")
    robot(mover, correction=c).go_to_named_pose("resting", Ctx())
    assert mover.goals[0].correct_arm
    np.testing.assert_allclose(pose_to_matrix(mover.goals[0].arm_correction), c, atol=1e-12)


@pytest.mark.parametrize("mover, says", [
    (FakeMover(PlanningStatus.NO_MAP, "map service octomap_builder/get: timeout"), "timeout"),
    (FakeMover(PlanningStatus.PLANNING_FAILED, "goal configuration is in collision"),
     "in collision"),
    (FakeMover(PlanningStatus.INVALID_REQUEST, "busy with another request"), "busy"),
    (FakeMover(up=False), "not running"),
])
def test_without_a_planned_answer_the_arm_moves_straight_with_a_warning(mover, says):
    r = robot(mover)
    out = r.go_to_named_pose("resting", Ctx())
    assert out.success and r.arm.moves == ["resting"]
    assert len(r.log.warnings) == 1 and says in r.log.warnings[0], r.log.warnings


def test_a_lost_server_stops_the_arm_then_moves_straight():
    r = robot(FakeMover(), wait_says="the action server stopped answering")
    assert r.go_to_named_pose("resting", Ctx()).success
    assert r.stopped and r.arm.moves == ["resting"] and "stopped answering" in r.log.warnings[0]


def test_a_planned_move_that_stopped_short_is_reported_not_repeated():
    r = robot(FakeMover(PlanningStatus.EXECUTION_FAILED, "arm stopped 0.280 rad from 'resting'"))
    out = r.go_to_named_pose("resting", Ctx())
    assert not out.success and "0.280 rad" in out.message and r.arm.moves == []


def test_preemption_is_raised():
    r = robot(FakeMover(PlanningStatus.PREEMPTED, "preempted while moving"))
    with pytest.raises(Preempted):
        r.go_to_named_pose("resting", Ctx(preempt=True))
    assert r.arm.moves == []
