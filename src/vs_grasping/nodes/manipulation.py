"""Manipulation API for the Kinova arm, after the reference system's `kinova_manipulation` MBot class.

    from vs_grasping.nodes.manipulation import KinovaManipulation
    arm = KinovaManipulation()          # inside an initialised rospy node
    arm.go_to_pose("resting"); arm.close_gripper(); arm.move_eef_relative(0, 0, 0.05)
    reply = arm.grasp_object("bottle")  # the whole pipeline (grasp_manager's /grasp_object)

Talks to the arm driver's interfaces (the real Kinova driver or pybullet_bridge): `/joint_states`,
action `arm/follow_joint_trajectory`, action `arm/finger_positions`. Forward and inverse
kinematics use `robot_description`, i.e. the model the stack believes. Every motion call returns
an `Outcome` (success, code, message) instead of raising. Motion calls take an optional
`preempted` callable: polled while waiting; when it returns True the goal is cancelled (the
driver stops the arm) and the Outcome is PREEMPTED.

Straight lines are timed time-optimally (TOPP-RA, robot.trajectory.JointTrajectory.time_optimal)
within `speed_fraction` of the Kinova joint speed limits (36 deg/s joints 1-3, 48 deg/s joints
4-6, the URDF's) and an acceleration that reaches that speed in `accel_time` s; joint moves are a
cubic whose peak speed is that fraction of the limits.

Named poses come from config/arm_poses.yaml (rad). `go_to_pose` moves straight in joint space,
taking the short way round on continuous joints, with no collision check; the grasp pipeline
plans its moves to named poses instead (pregrasp_planner's move_to_joints action, RRT-Connect
against the OctoMap) and uses this one only when the planner cannot answer.
"""
import importlib
import threading
from dataclasses import dataclass

import numpy as np
import rospy
import actionlib
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg, JointTrajectoryPoint

from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryGoal,
                             SetFingerPositionsAction, SetFingerPositionsGoal, SimStatus)
from vs_grasping.nodes.ros_io import GoalWatch
from vs_grasping.planning.arm_motion import joint_move, straight_line
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.names import ARM_JOINTS, BASE_FRAME, END_EFFECTOR_FRAME
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.robot.trajectory import JointTrajectory


@dataclass
class Outcome:
    success: bool
    code: int          # vs_grasping/SimStatus code of the driver's reply (or INVALID_REQUEST)
    message: str
    positions: tuple = ()   # finger goals: closure reached per finger, 0 open .. 100 closed


class KinovaManipulation:
    """Arm and gripper functions; construct after rospy.init_node()."""

    def __init__(self, speed_fraction=0.5, timeout=60.0, accel_time=0.25):
        if not 0.0 < speed_fraction <= 1.0:
            raise ValueError("speed_fraction must be in (0, 1]")
        if not 0.0 < accel_time <= 5.0:
            raise ValueError("accel_time must be in (0, 5] s")
        self.speed_fraction = speed_fraction
        self.accel_time = accel_time
        # the straight lines are timed by TOPP-RA: imported here, or the first lift of a stack
        # waits ~0.9 s of sim time for it with the object in the fingers (issue 18)
        importlib.import_module("toppra")
        self.timeout = timeout
        self.poses = load_named_poses()
        self.kin = ArmKinematics(rospy.get_param("robot_description"), root=BASE_FRAME,
                                 tip=END_EFFECTOR_FRAME)
        self.continuous = np.array(self.kin.continuous, dtype=bool)
        self._joint_lock = threading.Lock()
        self._q = self._qd = None
        self._named = {}            # joint name -> latest position (rad), any driver's
        rospy.Subscriber("/joint_states", JointState, self._on_joints, queue_size=1)
        self.traj_client = actionlib.SimpleActionClient("arm/follow_joint_trajectory",
                                                        FollowJointTrajectoryAction)
        self.finger_client = actionlib.SimpleActionClient("arm/finger_positions",
                                                          SetFingerPositionsAction)
        for client in (self.traj_client, self.finger_client):
            if not client.wait_for_server(rospy.Duration(timeout)):
                raise RuntimeError("arm driver action %s not available" % client.action_client.ns)

    def _on_joints(self, msg):
        # the process's one /joint_states subscriber (arm driver and head driver alike)
        with self._joint_lock:
            self._named.update(zip(msg.name, msg.position))
            if all(n in msg.name for n in ARM_JOINTS):
                idx = [msg.name.index(n) for n in ARM_JOINTS]
                self._q = np.array(msg.position)[idx]
                self._qd = (np.array(msg.velocity)[idx]
                            if len(msg.velocity) == len(msg.name) else None)

    def latest_arm_state(self):
        """(q, qd) of the last /joint_states with the arm joints (rad, rad/s; qd None when the
        driver sends no velocities), or (None, None) before the first; never blocks."""
        with self._joint_lock:
            return self._q, self._qd

    def latest_position(self, joint_name):
        """Last reported position (rad) of any joint on /joint_states (e.g. the head's pan), or
        None when it was never reported."""
        with self._joint_lock:
            return self._named.get(joint_name)

    def joint_positions(self, timeout=5.0):
        """Current arm joint positions (rad, j1..j6) from /joint_states."""
        deadline = rospy.get_time() + timeout
        while not rospy.is_shutdown():
            with self._joint_lock:
                if self._q is not None:
                    return self._q.copy()
            if rospy.get_time() > deadline:
                raise RuntimeError("no /joint_states with the arm joints")
            rospy.sleep(0.01)

    # ------------------------------------------------------------------ fingers
    def _wait(self, client, limit, preempted):
        """None when the goal finished, else an Outcome (timed out, preempted, or its server
        gone: ros_io.GoalWatch, e.g. a driver or simulator that died; goal cancelled)."""
        deadline, watch = rospy.get_time() + limit, GoalWatch(client)
        while not client.wait_for_result(rospy.Duration(0.05)):
            if preempted is not None and preempted():
                client.cancel_goal()
                return Outcome(False, SimStatus.PREEMPTED, "preempted")
            gone = watch.gone()
            if gone:
                client.cancel_goal()
                client.stop_tracking_goal()
                return Outcome(False, SimStatus.PREEMPTED, gone)
            if rospy.get_time() > deadline or rospy.is_shutdown():
                client.cancel_goal()
                return Outcome(False, SimStatus.PREEMPTED, "goal timed out after %.1f s" % limit)
        return None

    def set_fingers(self, finger1, finger2, finger3, preempted=None):
        """Finger goals, 0 open .. 100 closed; STALLED on an object counts as success. The
        Outcome's positions are the closures reached."""
        self.finger_client.send_goal(SetFingerPositionsGoal(positions=[finger1, finger2, finger3]))
        failed = self._wait(self.finger_client, self.timeout, preempted)
        if failed is not None:
            return failed
        result = self.finger_client.get_result()
        st = result.status
        return Outcome(st.code in (SimStatus.SUCCESS, SimStatus.STALLED), st.code, st.message,
                       tuple(result.positions))

    def open_gripper(self, preempted=None):
        return self.set_fingers(0, 0, 0, preempted)

    def close_gripper(self, preempted=None):
        return self.set_fingers(100, 100, 100, preempted)

    def stop(self):
        """Cancel the running trajectory and finger goals (the driver holds the arm)."""
        self.traj_client.cancel_all_goals()
        self.finger_client.cancel_all_goals()

    # ------------------------------------------------------------------ arm
    @property
    def max_velocity(self):
        """rad/s per joint of the arm's motions: speed_fraction of the limits."""
        return self.kin.max_velocity * self.speed_fraction

    @property
    def max_acceleration(self):
        """rad/s^2 per joint: max_velocity reached in accel_time."""
        return self.max_velocity / self.accel_time

    def execute(self, trajectory: JointTrajectory, goal_tolerance=0.0, preempted=None):
        """Send a joint trajectory (ARM_JOINTS order) and wait for the driver's result."""
        msg = JointTrajectoryMsg(joint_names=list(ARM_JOINTS))
        for t, q, v in zip(trajectory.times, trajectory.positions, trajectory.velocities):
            msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=v.tolist(),
                                                   time_from_start=rospy.Duration(float(t))))
        self.traj_client.send_goal(FollowJointTrajectoryGoal(trajectory=msg,
                                                             goal_tolerance=goal_tolerance))
        failed = self._wait(self.traj_client, trajectory.duration + self.timeout, preempted)
        if failed is not None:
            return failed
        st = self.traj_client.get_result().status
        return Outcome(st.code == SimStatus.SUCCESS, st.code, st.message)

    def go_to_joints(self, q_goal, preempted=None):
        # the cubic (peak speed mid-way), not the time-optimal profile (2.62 -> 2.25 s from
        # 'ready'): the straight joint path to 'resting' can brush the table or the object
        # (README 'On a real robot') and then stops 0.26-0.32 rad short, in about 1 of 3 smoke
        # grasps with either timing (issue 18); the grasp pipeline now plans that move
        # (pregrasp_planner/move_to_joints) and comes here only as its fallback
        traj, why = joint_move(self.kin, self.joint_positions(), q_goal, self.max_velocity)
        if traj is None:
            return Outcome(False, SimStatus.INVALID_REQUEST, why)
        return self.execute(traj, preempted=preempted)

    def go_to_pose(self, name, preempted=None):
        """Move to a named pose of config/arm_poses.yaml (e.g. 'resting')."""
        if name not in self.poses:
            return Outcome(False, SimStatus.INVALID_REQUEST, "unknown pose '%s' (known: %s)"
                           % (name, ", ".join(self.poses)))
        return self.go_to_joints(self.poses[name], preempted)

    def get_eef_pose(self):
        """4x4 pose of j2s6s300_end_effector in base_link (m), by forward kinematics of the
        believed model at the current joint positions."""
        return self.kin.fk(self.joint_positions())

    def move_eef_relative(self, x, y, z, steps_per_cm=1.0, preempted=None):
        """Translate the end effector by (x, y, z) m in base_link, orientation kept, along a
        straight line (planning.arm_motion.straight_line: IK at waypoints, each seeded by the
        previous one)."""
        traj, why = straight_line(self.kin, self.joint_positions(), (x, y, z), self.max_velocity,
                                  steps_per_cm, self.max_acceleration)
        if traj is None:
            return Outcome(False, SimStatus.INVALID_REQUEST, why)
        return self.execute(traj, preempted=preempted)

    # ------------------------------------------------------------------ the pipeline
    def grasp_object(self, object_class, timeout=300.0):
        """Grasp one object of `object_class` with the whole pipeline (grasp_manager's
        /grasp_object service). Returns its vs_grasping/GraspObjectResponse (success, code,
        message, final_error, duration, ...)."""
        from vs_grasping.srv import GraspObject
        rospy.wait_for_service("grasp_object", timeout=timeout)
        return rospy.ServiceProxy("grasp_object", GraspObject)(object_class=object_class)
