"""RosGraspRobot's non-blocking pregrasp request (nodes/grasp_robot.py PlannerGoal, issue 18):
the plan_and_execute goal is sent at once; waiting gives the result as move_to_pregrasp did;
a cancel cancels the goal and awaits its answer, and stops the arm from here when the planner
does not answer. The action client and the robot's transport are fakes: no ROS master."""
import numpy as np
import pytest
import rospy

from vs_grasping.msg import PlanAndExecutePregraspResult, PlanningStatus
from vs_grasping.nodes.grasp_robot import PlannerGoal, RosGraspRobot
from vs_grasping.nodes.ros_io import matrix_to_pose


class FakePlanner:
    def __init__(self, code=PlanningStatus.SUCCESS, answers_cancel=True):
        self.code, self.answers_cancel = code, answers_cancel
        self.goals, self.events = [], []

    def send_goal(self, goal, feedback_cb=None):
        self.goals.append(goal)
        self.events.append("send")

    def get_result(self):
        r = PlanAndExecutePregraspResult(status=PlanningStatus(code=self.code, message="done"),
                                         approach=[0.1, 0.2, 0.0], head_pan=-0.3)
        grasp = np.eye(4)
        grasp[:3, 3] = [0.6, -0.1, 0.8]
        r.grasp.pose = matrix_to_pose(grasp)
        return r

    def cancel_goal(self):
        self.events.append("cancel")

    def wait_for_result(self, timeout):
        self.events.append("wait_for_result")
        return self.answers_cancel

    def stop_tracking_goal(self):
        self.events.append("stop_tracking")


class Ctx:
    def preempt_requested(self):
        return False


@pytest.fixture(autouse=True)
def ros_time(monkeypatch):
    """The goal's stamp without a node: a fixed time."""
    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time(5)))


def robot(planner, wait_says=""):
    r = RosGraspRobot.__new__(RosGraspRobot)       # no rospy: only what the request touches
    r.planner, r.action_timeout, r.arm_correction = planner, 60.0, None
    r.waited = []
    r._wait = lambda client, ctx, limit: r.waited.append(client) or wait_says
    r.stopped = 0
    r.stop_arm = lambda: setattr(r, "stopped", r.stopped + 1)
    return r


def test_the_goal_is_sent_at_once_and_the_result_comes_with_wait():
    planner = FakePlanner()
    r = robot(planner)
    pending = r.start_move_to_pregrasp([0.6, -0.1, 0.8], "bottle", [(0.1, 0.2, 0.0)], Ctx(),
                                       lambda state, message: None)
    assert planner.events == ["send"] and r.waited == []       # nothing waited for yet
    goal = planner.goals[0]
    assert goal.execute and goal.object_class == "bottle"
    assert list(goal.exclude_approaches) == [0.1, 0.2, 0.0]
    out = pending.wait(Ctx())
    assert r.waited == [planner] and out.code == PlanningStatus.SUCCESS
    np.testing.assert_allclose(out.grasp_pose[:3, 3], [0.6, -0.1, 0.8])
    assert out.approach == (0.1, 0.2, 0.0) and out.head_pan == -0.3 and r.stopped == 0


def test_a_wait_without_a_result_stops_the_arm():
    r = robot(FakePlanner(), wait_says="no result within 60 s")
    out = r.start_move_to_pregrasp([0.6, -0.1, 0.8], "bottle", [], Ctx(),
                                   lambda s, m: None).wait(Ctx())
    assert out.code == PlanningStatus.EXECUTION_FAILED and "no result within 60 s" in out.message
    assert r.stopped == 1


def test_cancel_awaits_the_planner_and_stops_the_arm_itself_when_it_does_not_answer():
    planner = FakePlanner()
    r = robot(planner)
    PlannerGoal(planner, r._wait, r.stop_arm, r.action_timeout).cancel()
    assert planner.events == ["cancel", "wait_for_result"] and r.stopped == 0
    planner = FakePlanner(answers_cancel=False)
    r = robot(planner)
    PlannerGoal(planner, r._wait, r.stop_arm, r.action_timeout).cancel()
    assert planner.events == ["cancel", "wait_for_result", "stop_tracking"] and r.stopped == 1
