"""The arm's simple motions as joint trajectories (ROS-free): joint-space moves that take the short
way round on continuous joints, and straight Cartesian lines of the end effector.

Timing: given max_acceleration (rad/s^2, per joint), time-optimal under the velocity and
acceleration limits (JointTrajectory.time_optimal, TOPP-RA); without it (cheap: the pregrasp
checks many lines and needs only their IK) a joint move is a cubic whose peak speed is the limit
and a line's IK points are spaced at the limiting joint's speed, slowed by LINE_SLOW_DOWN.

Units: rad, rad/s, rad/s^2, m, s. `kin` is a planning.kinematics.ArmKinematics of the believed model (the
chain the line is straight for, e.g. base_link -> j2s6s300_end_effector). Neither motion checks
collisions: that is the pregrasp planner's job.
"""
import numpy as np

from vs_grasping.robot.trajectory import JointTrajectory

LINE_MAX_JOINT_STEP = 0.3     # rad, largest joint change between two IK points of a line
LINE_MIN_SEGMENT = 0.05       # s, shortest time between two IK points
LINE_SLOW_DOWN = 1.5          # a line's segments take this much longer than at full speed


def shortest_goal(q_now, q_goal, continuous):
    """q_goal moved by whole turns on continuous joints so that each is nearest to q_now."""
    q_goal = np.array(q_goal, dtype=float)
    d = np.asarray(q_goal) - q_now
    wrapped = (d + np.pi) % (2 * np.pi) - np.pi
    return np.where(continuous, q_now + wrapped, q_goal)


def joint_move(kin, q_now, q_goal, max_velocity, max_acceleration=None):
    """(trajectory, "") of the linear joint move from q_now to q_goal (the short way round on
    continuous joints) within max_velocity (rad/s per joint) and, when given, max_acceleration
    (rad/s^2: time-optimal), or (None, why) when the goal is outside the joint limits."""
    q_goal = shortest_goal(q_now, q_goal, np.array(kin.continuous, dtype=bool))
    if not kin.within_limits(q_goal):
        return None, "goal outside the joint limits"
    traj = None
    if max_acceleration is not None and np.max(np.abs(q_goal - q_now)) > 1e-6:
        traj = JointTrajectory.time_optimal([q_now, q_goal], max_velocity, max_acceleration)
    return traj or JointTrajectory.linear(q_now, q_goal, max_velocity), ""


def straight_line(kin, q, offset, max_velocity, steps_per_cm=1.0, max_acceleration=None):
    """(trajectory, "") that translates the chain's tip by `offset` (3,) m in the chain's root
    frame, orientation kept, along a straight line: IK at one point per cm (steps_per_cm), each
    seeded by the previous one, timed within max_velocity (rad/s per joint) and, when given,
    max_acceleration (rad/s^2: time-optimal through the IK points), else slowed by
    LINE_SLOW_DOWN; or (None, why) when a point has no IK or needs a joint flip."""
    start = kin.fk(q)
    offset = np.asarray(offset, dtype=float)
    n = max(2, int(np.ceil(np.linalg.norm(offset) * 100 * steps_per_cm)) + 1)
    waypoints = [q]
    for s in np.linspace(0.0, 1.0, n)[1:]:
        target = start.copy()
        target[:3, 3] += s * offset
        res = kin.ik(target, seed=waypoints[-1])
        if not res.success:
            return None, "no IK %.0f%% along the move: %s" % (100 * s, res.message)
        if np.max(np.abs(res.q - waypoints[-1])) > LINE_MAX_JOINT_STEP:
            return None, "the straight line needs a joint flip %.0f%% along" % (100 * s)
        waypoints.append(res.q)
    if max_acceleration is not None:
        traj = JointTrajectory.time_optimal(waypoints, max_velocity, max_acceleration)
        if traj is not None:
            return traj, ""
    seg = [max(LINE_MIN_SEGMENT, np.max(np.abs(b - a) / max_velocity))
           for a, b in zip(waypoints, waypoints[1:])]
    times = np.concatenate([[0.0], np.cumsum(seg)]) * LINE_SLOW_DOWN
    return JointTrajectory(times, np.array(waypoints)), ""
