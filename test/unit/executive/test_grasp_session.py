"""Serving grasp requests (executive/grasp_session.py) and the grasp robot's bookkeeping
(executive/grasp_robot_core.py) without ROS: replies, BUSY, UNKNOWN_CLASS, a pipeline error,
the clean-ups, the episode log; detections, the held and live servo goal, the measured error."""
import math
import os

import numpy as np
import pytest

from test_grasp_states import G, FakeClock, FakeRobot
from vs_grasping.executive.episode_log import EpisodeLog
from vs_grasping.executive.grasp_robot_core import GraspRobotCore
from vs_grasping.executive.grasp_session import GraspSession
from vs_grasping.executive.grasp_states import (ABORTED, BUSY, SUCCESS, UNKNOWN_CLASS,
                                                GraspConfig, MotionOutcome)
from vs_grasping.executive.state_machine import ExecutionContext
from vs_grasping.srv import GraspObjectResponse


def session(robot, clock, log_dir=""):
    states = []
    s = GraspSession(robot, GraspConfig(), clock=clock.now, sleep=clock.sleep,
                     publish_state=lambda *a: states.append(a), log_dir=log_dir,
                     wall_clock=clock.now)
    s.states = states
    return s


def test_a_grasp_is_served_logged_and_cleaned_up(tmp_path):
    clock = FakeClock()
    robot = FakeRobot(clock)
    s = session(robot, clock, log_dir=str(tmp_path))
    transitions = []
    r = s.run("bottle", feedback=lambda state, message: transitions.append(state))
    assert r["code"] == SUCCESS and r["success"] and r["code_name"] == "SUCCESS", r["message"]
    GraspObjectResponse(**r)                         # exactly the service's fields
    np.testing.assert_allclose(r["object_position"], G + [0.03, 0.0, 0.0])   # the grasp point
    assert r["final_error"] == pytest.approx(0.006) and r["duration"] > 0
    assert transitions[0] == "START_LOCALIZER" and transitions[-1] == "succeeded"
    assert s.states[-1][0] is False and s.states[-1][3] == "succeeded"   # idle again
    assert os.path.exists(r["log"]) and os.path.exists(r["plot"])
    events = EpisodeLog.read_events(r["log"][:-len(".csv")] + "_events.csv")
    calibration = [e for e in events if e["kind"] == "calibration"]
    assert len(calibration) == 1 and "3.0 mm from the arm model's" in calibration[0]["message"]
    assert robot.names()[-1] == "stop_localizer" and "stop_arm" not in robot.names()
    assert s.episode is None and s.feedback is None and s.try_begin()   # the slot is free


def test_the_online_correction_goes_into_the_episode_log_and_the_diagnostics(tmp_path):
    from vs_grasping import diagnostics
    clock = FakeClock()
    robot = FakeRobot(clock)
    robot.measured_correction = np.eye(4)
    robot.measured_correction[:3, 3] = [0.0, 0.08, 0.0]
    robot.model_error = 0.08
    s = session(robot, clock, log_dir=str(tmp_path))
    r = s.run("bottle")
    assert r["code"] == SUCCESS, r["message"]
    events = EpisodeLog.read_events(r["log"][:-len(".csv")] + "_events.csv")
    corrections = [e["message"] for e in events if e["kind"] == "calibration" and
                   e["name"] == "ARM_CORRECTION"]
    assert corrections == ["online arm correction applied: x y z 0.0 80.0 0.0 mm, roll pitch "
                           "yaw 0.00 0.00 0.00 deg"], events
    report = diagnostics.calibration_report(s.hand_model_error, 0.02, s.arm_correction)
    assert report.values["online correction applied"] == "True"
    assert report.values["online correction (x y z m, roll pitch yaw rad)"].split()[1] == "0.0800"


def test_unknown_class_and_busy_answer_at_once():
    clock = FakeClock()
    s = session(FakeRobot(clock), clock)
    r = s.run("anvil")
    assert r["code"] == UNKNOWN_CLASS and "bottle, cup" in r["message"] and r["duration"] == 0
    assert s.try_begin()
    r = s.run("bottle")
    assert (r["code"], r["code_name"], r["message"]) == (BUSY, "BUSY", "busy with another grasp")
    assert math.isnan(r["final_error"]) and all(math.isnan(v) for v in r["object_position"])


def test_a_pipeline_error_aborts_and_stops_the_arm():
    clock = FakeClock()
    robot = FakeRobot(clock)

    def broken(*a):
        raise ZeroDivisionError("oops")
    robot.wait_for_hand = broken
    s = session(robot, clock)
    r = s.run("bottle")
    assert r["code"] == ABORTED and "oops" in r["message"]
    assert "stop_arm" in robot.names() and robot.names()[-1] == "stop_localizer"


def test_sampling_only_while_a_request_runs():
    clock = FakeClock()
    s = session(FakeRobot(clock), clock)
    asked = []
    s.sample(0.01, lambda: asked.append(1), lambda: (None, None))
    assert asked == []                               # idle: not even the hand is looked up


class Core(GraspRobotCore):
    """GraspRobotCore over fake primitives: camera 1 m above base_link, looking down."""

    def __init__(self, clock):
        super().__init__(arm=None, head_model=None, clock=clock.now)
        self.pan, self.commands, self.announced = 0.0, [], []
        self.t_cam = np.diag([1.0, -1.0, -1.0, 1.0])
        self.t_cam[2, 3] = 1.0

    @property
    def head_pan(self):
        return self.pan

    def _command_head(self, pan):
        self.commands.append(pan)
        self.pan = pan                                 # an instant head

    def _announce_class(self, object_class):
        self.announced.append(object_class)

    def _camera_from_base(self):
        return self.t_cam


def test_core_detections_goals_and_the_measured_error():
    clock = FakeClock()
    core = Core(clock)
    ctx = ExecutionContext("TEST", clock=clock.now, sleep=clock.sleep)
    core.start_localizer("bottle")
    assert core.wants_detection("bottle") and not core.wants_detection("cup")
    for dz in (0.0, 0.002, 0.004):
        core.add_detection(G + [0, 0, dz])
    obs = core.observe_target(ctx, frames=3, timeout=1.0)
    assert obs is not None and obs.count == 3
    np.testing.assert_allclose(obs.point, G + [0, 0, 0.002])
    clock.sleep(0.01)
    core.add_detection(G + [0.0, 0.2, 0.0])            # another object of the class
    core.add_detection(G + [0.01, 0.0, 0.0])
    assert core.observe_target(ctx, frames=1, timeout=0.1).count == 2
    obs = core.observe_target(ctx, frames=1, timeout=0.1, near=G, radius=0.06)
    assert obs is not None and obs.count == 1          # only the chosen object's
    np.testing.assert_allclose(obs.point, G + [0.01, 0.0, 0.0])
    assert core.held_servo_goal() is None              # no offset yet
    core.set_servo_goal_offset([0.03, 0.0, 0.0])
    assert core.live_goal_offset([0.1, 0.2, 0.5]) == pytest.approx([0.03, 0.0, 0.0])
    core.hold_target(G)
    assert core.live_goal_offset([0.1, 0.2, 0.5]) is None   # the held g rules
    goal = core.held_servo_goal()
    np.testing.assert_allclose(goal, core.t_cam[:3, :3] @ (G + [0.03, 0, 0]) + core.t_cam[:3, 3])
    assert math.isnan(core.hand_model_error())          # no hand seen yet
    core.hand_seen(goal + [0.0, 0.0, 0.004])
    assert core.measured_error() == pytest.approx(0.004)
    # the tags' hand (camera 1 m above base_link, looking down) against the model's
    core.model_hand_pose = lambda: np.eye(4)
    h_base = core.t_cam[:3, :3].T @ (goal + [0.0, 0.0, 0.004] - core.t_cam[:3, 3])
    assert core.hand_model_error() == pytest.approx(np.linalg.norm(h_base))
    assert core.wait_for_hand(ctx, 0.5) is True
    clock.sleep(0.1)
    assert core.wait_for_hand(ctx, 0.5) is False       # seen before the wait began
    core.turn_head(0.5, ctx)
    assert core.commands == [0.5] and core.announced == ["bottle", "bottle"]  # re-measured
    core.stop_localizer()
    assert core.announced[-1] == "" and core.held_servo_goal() is None


def test_core_motions_go_through_the_arm_port():
    clock = FakeClock()
    core = Core(clock)
    calls = []

    class Arm:
        def set_fingers(self, a, b, c, preempted=None):
            calls.append(("fingers", a, b, c))
            return MotionOutcome(True, "ok", (a, b, c))

    core.arm = Arm()
    ctx = ExecutionContext("TEST", clock=clock.now, sleep=clock.sleep)
    out = core.set_fingers(100.0, ctx)
    assert out.success and out.positions == (100.0, 100.0, 100.0) and calls


def test_core_online_correction_from_the_tag_poses_and_the_moves_it_turns():
    """C from the tags' hand pose (camera frame, averaged) against the model's; in force, the
    hand is the corrected one and base_link moves are turned into the model's axes."""
    from vs_grasping.robot.arm_calibration import matrix_from_pose6
    clock = FakeClock()
    core = Core(clock)
    ctx = ExecutionContext("TEST", clock=clock.now, sleep=clock.sleep)
    model = matrix_from_pose6([0.5, -0.1, 0.8, 0.1, 1.2, -0.3])      # the model's hand
    core.model_hand_pose = lambda: model.copy()
    truth = matrix_from_pose6([0.04, 0.02, -0.01, 0.0, 0.0, 0.2])    # real arm = truth x model
    assert core.measure_arm_correction(ctx, frames=3, timeout=0.2) is None   # no pose yet
    seen_cam = core.t_cam @ truth @ model                            # the real hand, camera
    for _ in range(3):
        core.hand_seen(seen_cam[:3, 3], seen_cam[:3, :3])
    core.hand_seen([0.0, 0.0, 0.5])                 # a position without rotation: no pose
    np.testing.assert_allclose(core.measure_arm_correction(ctx, frames=3, timeout=0.2), truth,
                               atol=1e-9)           # the earlier poses, none arriving meanwhile
    t0 = clock.now()
    core.hand_seen(seen_cam[:3, 3], seen_cam[:3, :3])
    clock.t = t0                                    # arrives as the measurement starts
    np.testing.assert_allclose(core.measure_arm_correction(ctx, frames=1, timeout=0.2), truth,
                               atol=1e-9)
    # poses seen since the arm stood count at once: no wait for new ones
    clock.t = t0 + 1.0
    for _ in range(3):
        core.hand_seen(seen_cam[:3, 3], seen_cam[:3, :3])
    start = clock.now()
    np.testing.assert_allclose(core.measure_arm_correction(ctx, frames=3, timeout=0.5,
                                                           since=t0 + 0.5), truth, atol=1e-9)
    assert clock.now() == start
    moves = []

    class Arm:
        def move_eef_relative(self, x, y, z, preempted=None):
            moves.append(np.array([x, y, z]))
            return MotionOutcome(True, "ok")
    core.arm = Arm()
    np.testing.assert_allclose(core.believed_hand_position(), model[:3, 3])
    core.set_arm_correction(truth)
    np.testing.assert_allclose(core.believed_hand_position(), (truth @ model)[:3, 3], atol=1e-12)
    assert core.move_hand_relative([0.0, 0.0, 0.05], ctx).success
    np.testing.assert_allclose(truth[:3, :3] @ moves[-1], [0.0, 0.0, 0.05], atol=1e-12)
    goal = np.array([0.6, 0.0, 0.85])
    core.move_hand_to(goal, ctx)                    # the real hand ends at the goal
    np.testing.assert_allclose(truth[:3, :3] @ (model[:3, 3] + moves[-1]) + truth[:3, 3], goal,
                               atol=1e-12)
    core.set_arm_correction(None)
    core.move_hand_relative([0.0, 0.0, 0.05], ctx)
    np.testing.assert_allclose(moves[-1], [0.0, 0.0, 0.05])


def test_the_shipped_grasp_yaml_fills_both_readers(pytestconfig):
    import yaml
    from vs_grasping.nodes.grasp_manager import NODE_KEYS, GraspManagerParams
    from vs_grasping.params import fill_dataclass
    d = yaml.safe_load(open(pytestconfig.rootpath / "config" / "grasp.yaml"))
    cfg = fill_dataclass(GraspConfig, {k: v for k, v in d.items() if k not in NODE_KEYS})
    node = fill_dataclass(GraspManagerParams, {k: d[k] for k in NODE_KEYS if k in d})
    assert cfg.state_timeouts["MOVE_TO_PREGRASP"] == 90.0 and cfg.sweep_pans == (-0.6, -0.2, 0.2)
    assert node.log_rate == 20.0 and node.arm_speed_fraction == 0.95
    assert node.log_dir == os.path.expanduser("~/.ros/vs_grasping/episodes")
    with pytest.raises(ValueError, match="log_rate"):
        fill_dataclass(GraspManagerParams, {"log_rate": 0.0})


def test_a_huge_class_name_is_not_repeated_in_the_reply():
    clock = FakeClock()
    s = session(FakeRobot(clock), clock)
    r = s.run("x" * 10000)
    assert r["code"] == UNKNOWN_CLASS and len(r["message"]) < 200, len(r["message"])
    assert "(10000 characters)" in r["message"]
    assert "'бутылка'" in s.run("бутылка")["message"]       # short names as given
