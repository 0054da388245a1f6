"""IK rate on pregrasp-like targets, RRT-Connect with OctoMap-style obstacles, timing, failures."""
import math
import time

import numpy as np
import pytest

from vs_grasping.planning.collision import ArmCollisionChecker
from vs_grasping.planning.motion_planner import (PLANNING_FAILED, SUCCESS, JointSpacePlanner,
                                                 PlannerConfig, sample_trajectory, time_path,
                                                 time_path_optimal)
from vs_grasping.robot.trajectory import JointTrajectory
from vs_grasping.sim.objects import TableSpec
from vs_grasping.robot.poses import load_named_poses

POSES = load_named_poses()
RES = 0.015


def table_and_box():
    t = TableSpec()
    xs = np.arange(t.near_edge_x + RES / 2, t.near_edge_x + t.depth, RES)
    ys = np.arange(t.centre_y - t.width / 2 + RES / 2, t.centre_y + t.width / 2, RES)
    x, y = np.meshgrid(xs, ys)
    table = np.c_[x.ravel(), y.ravel(), np.full(x.size, t.height - RES / 2)]
    axes = [np.arange(0.41, 0.49, RES), np.arange(-0.32, -0.20, RES), np.arange(0.745, 0.92, RES)]
    box = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    return np.vstack([table, box])


@pytest.fixture(scope="module")
def checker(urdf):
    c = ArmCollisionChecker(urdf)
    c.set_obstacles(table_and_box(), RES)
    return c


def pregrasp_targets(kin, checker, n, seed):
    """Reachable hand poses over the table (from random free configurations)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = kin.random_q(rng, margin=0.1)
        p = kin.fk(q)
        if 0.40 < p[0, 3] < 0.75 and -0.35 < p[1, 3] < 0.1 and 0.76 < p[2, 3] < 0.95 \
                and checker.is_valid(q):
            out.append((q, p))
    return out


def test_ik_rate_and_time_on_pregrasp_targets(kin, checker):
    targets = pregrasp_targets(kin, checker, 150, seed=11)
    ok, times = 0, []
    for i, (_, pose) in enumerate(targets):
        t0 = time.thread_time()         # CPU time: what IK costs, whatever else runs
        res = kin.ik(pose, seed=POSES["ready"], limit_margin=0.0, rng=i)
        times.append(time.thread_time() - t0)
        ok += res.success
    rate = ok / len(targets)
    print("IK on %d pregrasp targets: %.3f success, median %.2f ms, p95 %.2f ms CPU"
          % (len(targets), rate, 1e3 * np.median(times), 1e3 * np.percentile(times, 95)))
    assert rate >= 0.99
    assert np.median(times) < 0.01


def test_time_path_respects_speed_limits(kin):
    path = np.array([POSES["resting"], POSES["ready"], np.array(POSES["ready"]) + 0.3])
    vmax = kin.max_velocity * 0.8
    traj = time_path(path, vmax, accel_time=0.5, dense_step=0.05)
    traj.check_velocity(vmax * 1.0001)
    np.testing.assert_allclose(traj.positions[0], path[0])
    np.testing.assert_allclose(traj.positions[-1], path[-1])
    # sampled velocity stays within the limits too (Hermite between points)
    for t in np.linspace(0, traj.duration, 400):
        _, v = traj.sample(t)
        assert np.all(np.abs(v) <= vmax * 1.1)
    # the slowest possible time: longest joint at full speed
    assert traj.duration >= np.max(np.abs(np.diff(path, axis=0)).sum(axis=0) / vmax) - 1e-6


def test_time_optimal_path_timing_keeps_the_limits_and_the_path_and_is_faster(kin):
    """TOPP-RA along a bent path: every joint within its speed and acceleration limits, on
    the polyline (within a few mrad: a spline through points dense_step apart), at rest at both
    ends, and shorter than the trapezoid along the path (which runs every joint below its
    limit wherever another joint is the slowest)."""
    rest = np.array(POSES["resting"])       # a bend like a pregrasp path's (up, then over)
    path = np.array([rest, rest + [0.0, 0.5, -0.1, 0.0, -0.1, 0.4],
                     rest + [0.4, -0.3, -0.8, 1.9, -1.2, 1.1]])
    vmax, accel_time = kin.max_velocity * 0.95, 0.25
    fast = time_path_optimal(path, vmax, accel_time=accel_time, dense_step=0.05)
    slow = time_path(path, vmax, accel_time=accel_time, dense_step=0.05)
    t = np.linspace(0.0, fast.duration, 2000)
    q, v = sample_trajectory(fast, t)
    assert np.all(np.abs(v) <= vmax * 1.02)
    acc = np.diff(fast.velocities, axis=0) / np.diff(fast.times)[:, None]
    assert np.all(np.abs(acc) <= vmax / accel_time * 1.1)     # TOPP-RA grid: +6% seen
    np.testing.assert_allclose(fast.positions[0], path[0], atol=1e-9)
    np.testing.assert_allclose(fast.positions[-1], path[-1], atol=1e-9)
    assert np.all(fast.velocities[[0, -1]] == 0.0)
    dense = np.concatenate([a + np.linspace(0, 1, 200)[:, None] * (b - a)
                            for a, b in zip(path[:-1], path[1:])])
    off = [np.min(np.max(np.abs(dense - p), axis=1)) for p in q]
    assert max(off) < 0.01, "left the path by %.4f rad" % max(off)
    assert fast.duration < 0.92 * slow.duration, (fast.duration, slow.duration)
    assert fast.duration >= np.max(np.abs(np.diff(path, axis=0)).sum(axis=0) / vmax) - 1e-6


def test_the_trapezoid_timing_can_still_be_chosen(kin, checker):
    planner = JointSpacePlanner(kin, checker, PlannerConfig(timing="trapezoid"))
    path = np.array([POSES["resting"], POSES["ready"]])
    expected = time_path(path, kin.max_velocity * 0.8, 0.5, 0.05)
    assert planner._time(path).duration == pytest.approx(expected.duration)
    with pytest.raises(ValueError, match="timing"):
        PlannerConfig(timing="fastest").validate()


def test_plans_around_the_box_to_pregrasp_targets(kin, checker):
    planner = JointSpacePlanner(kin, checker, PlannerConfig(timeout=5.0, seed=3))
    q0 = np.array(POSES["resting"])
    times, detours = [], 0
    for q_goal, _ in pregrasp_targets(kin, checker, 6, seed=5):
        res = planner.plan(q0, q_goal)
        assert res.code == SUCCESS, res.message
        goal = planner.unwrap_goal(q0, q_goal)
        np.testing.assert_allclose(res.trajectory.positions[-1], goal, atol=1e-9)
        np.testing.assert_allclose(kin.fk(res.trajectory.positions[-1]), kin.fk(q_goal),
                                   atol=1e-9)
        assert checker.path_valid(res.trajectory.positions, 0.01)
        res.trajectory.check_velocity(kin.max_velocity)
        detours += not checker.edge_valid(q0, goal)
        times.append(res.planning_time)
    print("RRT-Connect: median %.3f s, max %.3f s" % (np.median(times), max(times)))
    assert detours >= 1, "no target needed a detour: the test proves nothing"


class FakeChecker:
    """A checker whose free space is valid_batch's; edges sampled at 50 points."""
    n_checks = 0

    def valid_batch(self, q):
        raise NotImplementedError

    def is_valid(self, q):
        return bool(self.valid_batch(q)[0])

    def edge_valid(self, q0, q1, resolution=None):
        s = np.linspace(0, 1, 50)[:, None]
        return bool(np.all(self.valid_batch(q0 + s * (q1 - q0))))

    def path_valid(self, path, resolution=None):
        return all(self.edge_valid(a, b) for a, b in zip(path[:-1], path[1:]))


class Islands(FakeChecker):
    """Only small balls around the start and the goal are free: no path exists."""

    def __init__(self, a, b):
        self.a, self.b = a, b

    def valid_batch(self, q):
        q = np.atleast_2d(q)
        return (np.min([np.max(np.abs(q - self.a), axis=1),
                        np.max(np.abs(q - self.b), axis=1)], axis=0) < 0.1)


def test_planning_failed_with_reasons(kin, checker):
    planner = JointSpacePlanner(kin, checker, PlannerConfig(timeout=0.3, attempts=1))
    q0 = np.array(POSES["resting"])
    # goal in the table
    low = kin.ik([0.6, -0.1, 0.70], seed=POSES["ready"], position_only=True, rng=0)
    assert low.success
    res = planner.plan(q0, low.q)
    assert res.code == PLANNING_FAILED and "goal configuration is in collision" in res.message

    goal = np.array(POSES["ready"])
    islands = JointSpacePlanner(kin, Islands(q0, goal), PlannerConfig(timeout=0.3, attempts=1))
    # the budget is CPU time (load does not shrink the search): so is the check that it stops
    t0 = time.thread_time()
    res = islands.plan(q0, goal)
    assert res.code == PLANNING_FAILED
    assert "no path within 0.30 s" in res.message
    assert time.thread_time() - t0 < 2.0


class Bubble(FakeChecker):
    """Everything is free except a small box around `centre` (max joint distance < size)."""

    def __init__(self, centre, size):
        self.centre, self.size = np.asarray(centre, float), size

    def valid_batch(self, q):
        return np.max(np.abs(np.atleast_2d(q) - self.centre), axis=1) >= self.size


def test_a_start_the_model_calls_in_collision_is_left_by_a_short_move_first(kin):
    q0, goal = np.array(POSES["resting"]), np.array(POSES["ready"])
    planner = JointSpacePlanner(kin, Bubble(q0, 0.04), PlannerConfig(timeout=0.5))
    res = planner.plan(q0, goal)
    assert res.code == SUCCESS, res.message
    assert "start in collision" in res.message
    np.testing.assert_allclose(res.path[0], q0)
    step = np.max(np.abs(res.path[1] - q0))
    assert 0.04 <= step <= planner.config.start_escape
    assert planner.checker.path_valid(res.path[1:])       # all but the escape is checked
    np.testing.assert_allclose(res.trajectory.positions[0], q0, atol=1e-9)
    np.testing.assert_allclose(res.trajectory.goal, goal, atol=1e-9)
    # no free configuration within start_escape, or escaping switched off: refused
    for bubble, cfg in ((Bubble(q0, 0.3), PlannerConfig()),
                        (Bubble(q0, 0.04), PlannerConfig(start_escape=0.0))):
        res = JointSpacePlanner(kin, bubble, cfg).plan(q0, goal)
        assert res.code == PLANNING_FAILED
        assert "start configuration is in collision" in res.message


def test_continuous_joints_take_the_short_way(kin, checker):
    planner = JointSpacePlanner(kin, checker, PlannerConfig())
    q0 = np.array(POSES["ready"])
    q1 = q0.copy()
    q1[5] -= 2 * math.pi - 0.2          # same pose as +0.2 rad
    np.testing.assert_allclose(planner.unwrap_goal(q0, q1)[5], q0[5] + 0.2, atol=1e-9)


def test_shipped_parameters_load_and_bad_ones_fail_fast():
    from vs_grasping import PACKAGE_ROOT
    from vs_grasping.planning.params import load_params, load_yaml
    import os
    p = load_yaml(os.path.join(PACKAGE_ROOT, "config", "planning.yaml"))
    assert p.octomap.resolution == pytest.approx(0.015)
    assert p.pregrasp.standoff == pytest.approx(0.08)
    assert p.pregrasp.height_threshold == pytest.approx(0.04)
    assert p.half_depth_for("cup") == pytest.approx(0.04)
    assert p.half_depth_for("unknown") == pytest.approx(0.035)
    with pytest.raises(ValueError, match="resolution"):
        load_params({"octomap": {"resolution": 0.5}})
    with pytest.raises(ValueError, match="unknown parameter"):
        load_params({"planner": {"timout": 1.0}})
    with pytest.raises(ValueError, match="speed_scale"):
        load_params({"planner": {"speed_scale": 2.0}})


def test_sample_trajectory_matches_joint_trajectory_sample(kin):
    path = np.array([POSES["resting"], POSES["ready"], np.array(POSES["ready"]) + 0.3])
    traj = time_path(path, kin.max_velocity * 0.8)
    late = JointTrajectory([0.5, 1.0, 2.0], path, np.ones((3, 6)))     # starts after t = 0
    for tr in (traj, late):
        ts = np.r_[-0.1, 0.0, np.linspace(0.0, tr.duration, 97), tr.times, tr.duration + 1.0]
        pos, vel = sample_trajectory(tr, ts)
        for t, p, v in zip(ts, pos, vel):
            want_p, want_v = tr.sample(t)
            np.testing.assert_allclose(p, want_p, atol=1e-12)
            np.testing.assert_allclose(v, want_v, atol=1e-12)


def test_simplify_keeps_every_edge_free_and_shortens(kin, checker):
    """The batched shortcutting: from zig-zag RRT-like paths, every edge of the result is free
    and it is no longer than the input; the fallback path is free edge by edge too."""
    planner = JointSpacePlanner(kin, checker, PlannerConfig(seed=4))
    q0 = np.array(POSES["resting"])
    rng = np.random.default_rng(9)
    shortened = 0
    for q_goal, _ in pregrasp_targets(kin, checker, 4, seed=21):
        res = planner.plan(q0, q_goal)
        assert res.success, res.message
        # a detour through the planned path's waypoints with random free side steps
        dense = [res.path[0]]
        for a, b in zip(res.path[:-1], res.path[1:]):
            for s in (0.33, 0.66):
                p = a + s * (b - a) + rng.normal(0, 0.05, 6)
                if checker.edge_valid(dense[-1], p):
                    dense.append(p)
            if checker.edge_valid(dense[-1], b):
                dense.append(b)
            else:
                dense = None
                break
        if dense is None or len(dense) < 4:
            continue
        dense = np.array(dense)
        assert checker.path_valid(dense)
        out, fallback = planner.simplify(dense, np.random.default_rng(0))
        length = lambda p: float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
        np.testing.assert_allclose(out[0], dense[0])
        np.testing.assert_allclose(out[-1], dense[-1])
        assert checker.path_valid(fallback)
        assert length(fallback) <= length(dense) + 1e-9
        assert length(out) <= length(fallback) + 1e-9
        shortened += length(out) < length(dense) - 1e-3
    assert shortened >= 2


def test_a_plan_continues_along_a_straight_line_at_once(kin, checker):
    """continue_straight: the pregrasp's approach line planned with the path and appended to its
    trajectory: one trajectory, the path's unchanged, then the line from the instant the arm
    is at rest at the path's goal (the hand moved by the offset, orientation kept, on the line
    within 1 mm), within the limits; a line in collision is refused with why (issue 18)."""
    planner = JointSpacePlanner(kin, checker, PlannerConfig(speed_scale=0.95, accel_time=0.25))
    q0 = np.array(POSES["resting"])
    q_behind, behind = pregrasp_targets(kin, checker, 1, seed=5)[0]
    plan = planner.plan(q0, q_behind)
    assert plan.success, plan.message
    offset = 0.06 * behind[:3, 2]                      # 6 cm along the approach (hand z)
    res = planner.continue_straight(plan, offset)
    assert res.success, res.message
    traj, first = res.trajectory, plan.trajectory
    n = len(first.times)
    np.testing.assert_array_equal(traj.times[:n], first.times)         # the path's, as planned
    np.testing.assert_array_equal(traj.positions[:n], first.positions)
    assert np.all(np.diff(traj.times) > 0) and np.all(traj.velocities[[n - 1, -1]] == 0.0)
    end = kin.fk(traj.goal)
    np.testing.assert_allclose(end[:3, 3], behind[:3, 3] + offset, atol=2e-4)
    np.testing.assert_allclose(end[:3, :3], behind[:3, :3], atol=2e-3)
    vmax = kin.max_velocity * 0.95
    q, v = sample_trajectory(traj, np.linspace(first.duration, traj.duration, 300))
    assert np.all(np.abs(v) <= vmax * 1.02)
    hand = np.array([kin.fk(x)[:3, 3] for x in q]) - behind[:3, 3]
    axis = offset / np.linalg.norm(offset)
    across = np.linalg.norm(hand - (hand @ axis)[:, None] * axis, axis=1)
    assert np.max(across) < 0.001, np.max(across)
    assert 0.3 < traj.duration - first.duration < 1.5            # 6 cm at the joint limits
    assert "then 6 cm straight" in res.message

    class LineInCollision:
        """Nothing within 3 cm of the pregrasp is free."""
        n_checks = 0

        def path_valid(self, path, resolution=None):
            return not any(np.linalg.norm(kin.fk(x)[:3, 3] - end[:3, 3]) < 0.03 for x in path)
    planner.checker = LineInCollision()
    blocked = planner.continue_straight(plan, offset)
    assert blocked.code == PLANNING_FAILED and blocked.message == "straight line: in collision"
    far = planner.continue_straight(plan, np.array([0.0, 0.0, 2.0]))   # out of reach
    assert far.code == PLANNING_FAILED and far.message.startswith("straight line: no IK")


def test_best_of_keeps_the_fastest_of_several_checked_paths(kin, checker):
    """best_of N: N RRT-Connect runs whose paths pass the final checks, the one with the
    shortest trajectory returned (and said so); 1: the first path, as before."""
    q0 = np.array(POSES["resting"])
    q_goal = next(q for q, _ in pregrasp_targets(kin, checker, 10, seed=5)
                  if not checker.edge_valid(q0, q))              # needs RRT-Connect
    for best_of in (1, 4):
        planner = JointSpacePlanner(kin, checker, PlannerConfig(timeout=5.0, best_of=best_of))
        finished, finish = [], planner._finish

        def recording(*args):
            out = finish(*args)
            finished.append(out)
            return out
        planner._finish = recording
        res = planner.plan(q0, q_goal)
        assert res.success, res.message
        durations = [r.trajectory.duration for r in finished if r.success]
        assert len(durations) == best_of
        assert res.trajectory.duration == min(durations)
        assert ("fastest of 4 runs" in res.message) == (best_of == 4)
        np.testing.assert_allclose(res.trajectory.goal, planner.unwrap_goal(q0, q_goal))
    with pytest.raises(ValueError, match="best_of"):
        PlannerConfig(best_of=0).validate()
