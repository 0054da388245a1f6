"""The mobile base core (vs_grasping.sim.base): limits, the command timeout, the pose controller
(holonomic and differential drive), goal frames; no simulator, no ROS."""
import math

import pytest

from vs_grasping.sim.base import (REACHED, TIMED_OUT, BaseLimits, BaseState, HolonomicBase,
                                  PoseController, PoseControllerParams, goal_in_odom,
                                  wrap_angle, yaw_from_quaternion)

DT = 1.0 / 240.0          # the simulator's physics step
CONTROL_PERIOD = 0.02     # s, as the bridge's driver updates the controller


def drive(base, controller, goal, t_max=40.0):
    """Run base + controller to the end; (final step, trace [(t, state)])."""
    controller.start(goal, 0.0)
    t, trace, step = 0.0, [], None
    next_update = 0.0
    while t < t_max:
        if t + 1e-9 >= next_update:
            step = controller.update(base.state.pose, t)
            if step.status != "running":
                break
            base.command(step.vx, step.vy, step.wz, t)
            next_update += CONTROL_PERIOD
        base.step(DT, t)
        t += DT
        trace.append((t, base.state))
    return step, trace


def assert_within_limits(trace, lim, dt=DT):
    prev = BaseState()
    for _, s in trace:
        assert abs(s.vx) <= lim.max_vx + 1e-9
        assert abs(s.vy) <= lim.max_vy + 1e-9
        assert abs(s.wz) <= lim.max_wz + 1e-9
        assert math.hypot(s.vx - prev.vx, s.vy - prev.vy) <= lim.max_linear_accel * dt + 1e-9
        assert abs(s.wz - prev.wz) <= lim.max_angular_accel * dt + 1e-9
        prev = s


def test_limits_validate():
    BaseLimits().validate()
    BaseLimits(max_vy=0.0).validate()
    for bad in (dict(max_vx=0.0), dict(max_vy=-0.1), dict(max_wz=math.nan),
                dict(max_linear_accel=0.0), dict(cmd_timeout=-1.0), dict(max_vx=math.inf)):
        with pytest.raises(ValueError):
            BaseLimits(**bad).validate()
    with pytest.raises(ValueError):
        PoseControllerParams(xy_tolerance=0.0).validate()


def test_speed_and_acceleration_limits_respected():
    lim = BaseLimits()
    base = HolonomicBase(lim)
    trace, t = [], 0.0
    for i in range(600):     # 2.5 s of a command far above the limits
        base.command(2.0, -1.0, 5.0, t)
        base.step(DT, t)
        t += DT
        trace.append((t, base.state))
    assert_within_limits(trace, lim)
    s = base.state
    # scaled as a whole: the command's direction and turn per metre are kept
    # (vx is the binding limit: 2.0 / 0.3 m/s; the turn follows at 5.0 * 0.3 / 2.0 rad/s)
    assert s.vx == pytest.approx(lim.max_vx, abs=1e-6)
    assert s.vx / s.vy == pytest.approx(-2.0, rel=1e-6)
    assert s.wz == pytest.approx(5.0 * lim.max_vx / 2.0, abs=1e-6)
    # ramping up takes the acceleration limit's time
    assert trace[int(0.1 / DT)][1].wz == pytest.approx(lim.max_angular_accel * 0.1, rel=0.05)


def test_differential_drive_never_moves_sideways():
    base = HolonomicBase(BaseLimits(max_vy=0.0))
    t = 0.0
    for _ in range(480):
        base.command(0.2, 0.3, 0.4, t)
        base.step(DT, t)
        t += DT
        assert base.state.vy == 0.0
    assert base.state.vx == pytest.approx(0.2, abs=1e-6)


def test_straight_drive_integrates_distance():
    base = HolonomicBase()
    t = 0.0
    for _ in range(int(4.0 / DT)):
        base.command(0.2, 0.0, 0.0, t)
        base.step(DT, t)
        t += DT
    # 0.4 s ramp to 0.2 m/s (0.04 m), then 3.6 s at 0.2 m/s
    assert base.state.x == pytest.approx(0.04 + 0.72, abs=2e-3)
    assert base.state.y == pytest.approx(0.0, abs=1e-9)


def test_command_timeout_stops_the_base():
    lim = BaseLimits()
    base = HolonomicBase(lim)
    t = 0.0
    while t < 2.0:
        base.command(0.3, 0.0, 0.0, t)
        base.step(DT, t)
        t += DT
    last = t - DT
    assert base.state.vx == pytest.approx(0.3)
    # still moving within the timeout, then braking at the acceleration limit to rest
    while t < last + lim.cmd_timeout - DT:
        base.step(DT, t)
        t += DT
    assert base.state.vx == pytest.approx(0.3)
    stop_by = last + lim.cmd_timeout + 0.3 / lim.max_linear_accel + 2 * DT
    while t < stop_by:
        base.step(DT, t)
        t += DT
    assert not base.state.moving
    x = base.state.x
    base.step(DT, t)
    assert base.state.x == x


def test_non_finite_commands_refused():
    base = HolonomicBase()
    base.command(0.1, 0.0, 0.0, 0.0)
    for bad in ((math.nan, 0, 0), (0, math.inf, 0), (0, 0, -math.inf)):
        with pytest.raises(ValueError):
            base.command(*bad, 0.0)
    with pytest.raises(ValueError):
        base.command(0.1, 0.0, 0.0, math.nan)
    assert base.commanded(0.0) == (0.1, 0.0, 0.0)     # the last good command stays
    with pytest.raises(ValueError):
        PoseController(BaseLimits()).start((0.0, math.nan, 0.0), 0.0)


def test_stop_is_immediate():
    base = HolonomicBase()
    base.command(0.3, 0.0, 0.5, 0.0)
    for i in range(200):
        base.step(DT, i * DT)
    base.stop()
    assert not base.state.moving
    base.step(DT, 200 * DT)
    assert not base.state.moving


GOALS = [
    ((0.0, 0.0, 0.0), (-0.3, -0.2, 0.0)),          # the rostest's step back and sideways
    ((0.0, 0.0, 0.0), (0.5, 0.4, 1.2)),
    ((0.2, -0.1, 0.5), (-0.4, 0.3, -2.5)),
    ((0.0, 0.0, 3.0), (0.0, 0.0, -3.0)),           # a turn across +-pi (0.28 rad the short way)
    ((0.0, 0.0, 0.0), (0.004, 0.0, 0.0)),          # already within the tolerance in xy
]


@pytest.mark.parametrize("holonomic", [True, False], ids=["holonomic", "differential"])
@pytest.mark.parametrize("start,goal", GOALS)
def test_goal_reached_within_tolerance(holonomic, start, goal):
    lim = BaseLimits(max_vy=0.3 if holonomic else 0.0)
    params = PoseControllerParams()
    base = HolonomicBase(lim)
    base.reset(start)
    step, trace = drive(base, PoseController(lim, params), goal)
    assert step.status == REACHED
    x, y, yaw = base.state.pose
    assert math.hypot(x - goal[0], y - goal[1]) <= params.xy_tolerance
    assert abs(wrap_angle(yaw - goal[2])) <= params.yaw_tolerance
    assert_within_limits(trace, lim)
    if not holonomic:
        assert all(s.vy == 0.0 for _, s in trace)
    # braking in time: the last commanded speeds are small, the base stops within a few mm
    base.command(0.0, 0.0, 0.0, trace[-1][0] if trace else 0.0)
    for i in range(240):
        base.step(DT, 100.0 + i * DT)
    assert math.hypot(base.state.x - goal[0], base.state.y - goal[1]) <= params.xy_tolerance + 0.003


def test_holonomic_move_is_about_as_fast_as_the_limits_allow():
    lim = BaseLimits()
    base = HolonomicBase(lim)
    step, trace = drive(base, PoseController(lim), (-0.3, -0.2, 0.0))
    distance = math.hypot(0.3, 0.2)
    # accelerate, cruise, brake at the limits: ~1.9 s; the proportional finish adds a little
    assert trace[-1][0] < 2.0 * (distance / lim.max_vx + lim.max_vx / lim.max_linear_accel)
    # a straight path: the lateral deviation from the line stays under a centimetre
    for _, s in trace:
        cross = abs(s.x * -0.2 - s.y * -0.3) / distance
        assert cross < 0.01


def test_differential_drive_turns_before_driving():
    lim = BaseLimits(max_vy=0.0)
    base = HolonomicBase(lim)
    step, trace = drive(base, PoseController(lim), (0.0, 0.5, 0.0))   # 0.5 m to the left
    assert step.status == REACHED
    # it turns on the spot (no translation) while the heading error is large
    turning = [s for _, s in trace if abs(wrap_angle(math.pi / 2 - s.yaw)) > 0.4]
    assert turning and all(math.hypot(s.x, s.y) < 0.01 for s in turning[:20])
    assert max(s.yaw for _, s in trace) > 1.2                        # it faced the goal


def test_timeout_gives_up():
    lim = BaseLimits()
    ctrl = PoseController(lim, PoseControllerParams(timeout=1.0))
    ctrl.start((1.0, 0.0, 0.0), 0.0)
    assert ctrl.update((0.0, 0.0, 0.0), 0.5).status == "running"
    step = ctrl.update((0.0, 0.0, 0.0), 1.01)
    assert step.status == TIMED_OUT and (step.vx, step.vy, step.wz) == (0.0, 0.0, 0.0)


def test_goal_frames():
    base_pose = (1.0, 2.0, math.pi / 2)
    assert goal_in_odom("odom", 0.1, 0.2, 0.3, base_pose) == pytest.approx((0.1, 0.2, 0.3))
    # 0.3 m back and 0.2 m to the right of a base facing +y: odom (1.2, 1.7)
    for frame in ("base_link", "/base_footprint"):
        assert goal_in_odom(frame, -0.3, -0.2, 0.0, base_pose) == pytest.approx(
            (1.2, 1.7, math.pi / 2))
    with pytest.raises(ValueError, match="unknown goal frame 'map'"):
        goal_in_odom("map", 0, 0, 0, base_pose)
    with pytest.raises(ValueError, match="unknown goal frame"):
        goal_in_odom("", 0, 0, 0, base_pose)
    with pytest.raises(ValueError, match="not finite"):
        goal_in_odom("odom", math.nan, 0, 0, base_pose)


def test_yaw_from_quaternion():
    assert yaw_from_quaternion(0, 0, math.sin(0.4), math.cos(0.4)) == pytest.approx(0.8)
    assert yaw_from_quaternion(0, 0, 2 * math.sin(0.4), 2 * math.cos(0.4)) == pytest.approx(0.8)
    for bad in ((0, 0, 0, 0), (0, 0, math.nan, 1)):
        with pytest.raises(ValueError):
            yaw_from_quaternion(*bad)
