"""kinova_adapter: the grasp stack's arm interface on top of the kinova-ros driver.

Stack side (exactly pybullet_bridge's arm interface, so the stack does not change with the robot):
  arm/joint_velocity_command  sensor_msgs/JointState in   velocity rad/s, six arm joints (names
                                                          optional); stopped 0.1 s after the last
  arm/follow_joint_trajectory vs_grasping/FollowJointTrajectory action (rad, rad/s)
  arm/finger_positions        vs_grasping/SetFingerPositions action, 0 open .. 100 closed;
                              STALLED (a success) when the fingers stop on an object
  /joint_states               sensor_msgs/JointState out  the stack's joint names, rad, rad/s,
                              plus the joints of ~extra_joint_states (the head's driver)
Driver side (kinova-ros, under ~driver_namespace = /<robot_prefix>driver):
  in/joint_velocity                  kinova_msgs/JointVelocity, deg/s, streamed at ~stream_rate
                                     (100 Hz) while a command or a trajectory is live
  out/joint_state                    sensor_msgs/JointState in, <prefix>joint_1..6 and fingers
  fingers_action/finger_positions    kinova_msgs/SetFingersPosition action, 0..6800 counts; the
                                     driver ends a stalled goal ABORTED: that is STALLED here

Trajectories are executed by streaming velocities (robot.kinova.TrajectoryTracker: the path's
velocity plus position feedback at 100 Hz), not through the driver's joint_angles action, which
goes straight to one point at its own speed and would not follow a planned collision-free path.

Parameters: robot.kinova.KinovaAdapterParams (private, read once, validated).
The arithmetic lives in vs_grasping.robot.kinova; this node only wires it.
"""
import threading

import numpy as np
import rospy
import actionlib
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState

from kinova_msgs.msg import (FingerPosition, JointVelocity, SetFingersPositionAction,
                             SetFingersPositionGoal)
from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryFeedback,
                             FollowJointTrajectoryResult, SetFingerPositionsAction,
                             SetFingerPositionsFeedback, SetFingerPositionsResult, SimStatus)
from vs_grasping.nodes.ros_io import GoalWatch, read_params
from vs_grasping.robot.kinova import (FINGER_FIELDS, N_ARM, JointStateData, KinovaAdapterParams,
                                      TrajectoryTracker, VelocityStream, closure_to_counts,
                                      counts_to_closure, driver_to_stack_state, merge_states,
                                      rad_to_deg, to_kinova_joints, trajectory_for_arm,
                                      velocity_command)
from vs_grasping.robot.fingers import angle_to_closure
from vs_grasping.robot.names import ARM_JOINTS

POLL = 0.02        # s, between two checks of a running goal
OUTCOMES = {"succeeded": SimStatus.SUCCESS, "goal_missed": SimStatus.TOLERANCE_VIOLATED,
            "path_deviated": SimStatus.TOLERANCE_VIOLATED,
            "no_joint_states": SimStatus.INVALID_REQUEST}


GOAL_STATES = {getattr(GoalStatus, k): k for k in ("PENDING", "ACTIVE", "PREEMPTED", "SUCCEEDED",
                                                 "ABORTED", "REJECTED", "PREEMPTING", "RECALLING",
                                                 "RECALLED", "LOST")}


def status(code, message):
    return SimStatus(code=code, message=message)


def to_msg(state: JointStateData, stamp):
    msg = JointState(name=state.name, position=state.position, velocity=state.velocity,
                     effort=state.effort)
    msg.header.stamp = stamp
    return msg


def from_msg(msg) -> JointStateData:
    return JointStateData(list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort))


class KinovaAdapter:
    def __init__(self, p: KinovaAdapterParams):
        self.p, self.names, ns = p, p.names, p.namespace
        self.lock = threading.Lock()
        self.stream = VelocityStream(p.command_timeout)
        self.tracking = None            # [TrajectoryTracker, TrackStep or None] while a goal runs
        self.q, self.q_time, self.closure = None, -np.inf, None
        self.extra, self.extra_time = None, -np.inf
        self.last_stamp = rospy.Time(0)
        self.vel_pub = rospy.Publisher(ns + "/in/joint_velocity", JointVelocity, queue_size=10,
                                       tcp_nodelay=True)
        self.js_pub = rospy.Publisher("/joint_states", JointState, queue_size=50)
        rospy.Subscriber(ns + "/out/joint_state", JointState, self._on_driver_state,
                         queue_size=10, tcp_nodelay=True)
        rospy.Subscriber("arm/joint_velocity_command", JointState, self._on_velocity,
                         queue_size=1, tcp_nodelay=True)
        if p.extra_joint_states:
            rospy.Subscriber(p.extra_joint_states, JointState, self._on_extra, queue_size=10)
        self.finger_client = actionlib.SimpleActionClient(
            ns + "/fingers_action/finger_positions", SetFingersPositionAction)
        self.traj_server = actionlib.SimpleActionServer(
            "arm/follow_joint_trajectory", FollowJointTrajectoryAction, self._execute_trajectory,
            auto_start=False)
        self.finger_server = actionlib.SimpleActionServer(
            "arm/finger_positions", SetFingerPositionsAction, self._execute_fingers,
            auto_start=False)
        self.traj_server.start()
        self.finger_server.start()
        rospy.loginfo("kinova_adapter: stack arm interface on driver %s (%s), streaming at %.0f Hz",
                      ns, p.robot_prefix, p.stream_rate)

    # ------------------------------------------------------------------ driver -> stack
    def _on_driver_state(self, msg):
        state = driver_to_stack_state(from_msg(msg), self.names)
        if state is None:
            rospy.logwarn_throttle(5.0, "kinova_adapter: %s/out/joint_state without the joints %s"
                                   % (self.p.namespace, list(self.names.arm)))
            return
        now = rospy.get_time()
        with self.lock:
            if msg.header.stamp == self.last_stamp and not msg.header.stamp.is_zero():
                return          # a repeated stamp (tf would refuse it): nothing new
            self.last_stamp = msg.header.stamp
            self.q, self.q_time = np.array(state.position[:N_ARM]), now
            if len(state.position) > N_ARM:      # the fingers' closure, 0..100 (feedback)
                self.closure = angle_to_closure(state.position[N_ARM:N_ARM + 3])
            extra = self.extra if now - self.extra_time <= self.p.extra_joint_states_timeout else None
        self.js_pub.publish(to_msg(merge_states(state, extra), msg.header.stamp))

    def _on_extra(self, msg):
        with self.lock:
            self.extra, self.extra_time = from_msg(msg), rospy.get_time()

    # ------------------------------------------------------------------ velocity commands
    def _on_velocity(self, msg):
        try:
            v = velocity_command(msg.name, msg.velocity, self.p.max_velocity_rad)
        except ValueError as e:
            rospy.logwarn_throttle(1.0, "kinova_adapter: joint velocity command refused: %s" % e)
            return
        with self.lock:
            if self.tracking is not None:
                rospy.logwarn_throttle(1.0, "kinova_adapter: joint velocity command refused: a "
                                       "trajectory is being executed")
                return
            self.stream.set(v, rospy.get_time())

    def _cycle(self):
        """One streaming cycle: the trajectory's or the live command's velocity (rad/s), or None."""
        now = rospy.get_time()
        with self.lock:
            if self.tracking is None:
                return self.stream.command(now)
            tracker, done = self.tracking
            if done is not None:                        # ended; the goal's thread reports it
                return self.stream.command(now)
            if now - self.q_time > self.p.joint_state_timeout:
                step = tracker.step(now, self.q)
                step.outcome, step.message = "no_joint_states", (
                    "no %s/out/joint_state for %.2f s" % (self.p.namespace, now - self.q_time))
            else:
                step = tracker.step(now, self.q)
            if step.outcome is None:
                return step.velocity
            self.tracking[1] = step
            self.stream.set(np.zeros(N_ARM), now)      # stop: zeros for command_timeout
            return self.stream.command(now)

    def spin(self):
        rate, period = rospy.Rate(self.p.stream_rate), 1.0 / self.p.stream_rate
        last, missed, report = None, 0, rospy.get_time() + 5.0
        while not rospy.is_shutdown():
            v = self._cycle()
            now = rospy.get_time()
            if v is not None:
                self.vel_pub.publish(JointVelocity(**to_kinova_joints(rad_to_deg(v))))
                if last is not None:    # cycles this loop woke too late for (the arm idled them)
                    missed += max(0, int(round((now - last) / period)) - 1)
            last = now if v is not None else None
            if now >= report:
                if missed:
                    rospy.logwarn("kinova_adapter: %d streaming cycles missed in the last 5 s "
                                  "(this process starved: the arm moved slower than commanded)"
                                  % missed)
                missed, report = 0, now + 5.0
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break

    # ------------------------------------------------------------------ trajectories
    def _execute_trajectory(self, goal):
        result = FollowJointTrajectoryResult()
        server, p = self.traj_server, self.p
        try:
            with self.lock:
                if rospy.get_time() - self.q_time > p.joint_state_timeout:
                    raise ValueError("no joint states from the driver (%s/out/joint_state) for "
                                     "%.1f s" % (p.namespace, rospy.get_time() - self.q_time))
                traj = trajectory_for_arm(goal.trajectory.joint_names, [
                    (pt.time_from_start.to_sec(), pt.positions, pt.velocities)
                    for pt in goal.trajectory.points], self.q, p.start_tolerance,
                    p.max_velocity_rad)
                tracker = TrajectoryTracker(traj, rospy.get_time(), p.trajectory_gain,
                                            p.max_velocity_rad,
                                            goal.goal_tolerance or p.goal_tolerance,
                                            goal.goal_time_tolerance or p.goal_time_tolerance,
                                            p.path_tolerance)
                self.stream.clear()
                self.tracking = [tracker, None]
        except ValueError as e:
            rospy.logwarn("kinova_adapter: trajectory refused: %s" % e)
            result.status = status(SimStatus.INVALID_REQUEST, str(e))
            server.set_aborted(result, str(e))
            return
        feedback = FollowJointTrajectoryFeedback(joint_names=list(ARM_JOINTS))
        while True:
            with self.lock:
                done, q = self.tracking[1], self.q
                if done is None and (server.is_preempt_requested() or rospy.is_shutdown()):
                    self.tracking = None
                    self.stream.set(np.zeros(N_ARM), rospy.get_time())   # stop the arm
                    result.final_error = float(np.max(np.abs(q - traj.goal)))
                    result.status = status(SimStatus.PREEMPTED, "preempted")
                    server.set_preempted(result, "preempted")
                    return
                if done is not None:
                    self.tracking = None
            if done is not None:
                code = OUTCOMES[done.outcome]
                result.final_error, result.status = done.final_error, status(code, done.message)
                (rospy.loginfo if code == SimStatus.SUCCESS else rospy.logwarn)(
                    "kinova_adapter: trajectory of %.1f s ended: %s" % (traj.duration, done.message))
                (server.set_succeeded if code == SimStatus.SUCCESS else server.set_aborted)(
                    result, done.message)
                return
            t = rospy.get_time() - tracker.t0
            feedback.desired = traj.sample(t)[0].tolist()
            feedback.actual, feedback.time_from_start = q.tolist(), t
            server.publish_feedback(feedback)
            rospy.sleep(POLL)

    # ------------------------------------------------------------------ fingers
    def _execute_fingers(self, goal):
        result, server = SetFingerPositionsResult(), self.finger_server
        target = np.asarray(goal.positions, dtype=float)

        def finish(code, message, positions, setter):
            result.status = status(code, message)
            result.positions = [float(x) for x in positions]
            setter(result, message)

        if target.shape != (3,) or not np.all(np.isfinite(target)) or \
                np.any(target < 0) or np.any(target > 100):
            return finish(SimStatus.INVALID_REQUEST, "finger goals must be 3 values in [0, 100], "
                          "got %s" % list(goal.positions), [0.0] * 3, server.set_aborted)
        if not self.finger_client.wait_for_server(rospy.Duration(self.p.driver_wait)):
            return finish(SimStatus.INVALID_REQUEST, "driver finger action %s/fingers_action/"
                          "finger_positions not available" % self.p.namespace, [0.0] * 3,
                          server.set_aborted)
        counts = closure_to_counts(target)
        self.finger_client.send_goal(SetFingersPositionGoal(
            fingers=FingerPosition(**dict(zip(FINGER_FIELDS, counts.tolist())))))
        deadline = rospy.get_time() + self.p.finger_timeout
        feedback, watch = SetFingerPositionsFeedback(), GoalWatch(self.finger_client)
        while not self.finger_client.wait_for_result(rospy.Duration(POLL)):
            with self.lock:
                closure = self.closure
            if closure is not None:
                feedback.positions = [float(x) for x in closure]
                server.publish_feedback(feedback)
            if server.is_preempt_requested() or rospy.is_shutdown():
                self.finger_client.cancel_goal()
                self.finger_client.wait_for_result(rospy.Duration(2.0))
                return finish(SimStatus.PREEMPTED, "preempted", self._reached(), server.set_preempted)
            gone = watch.gone()
            if gone:                  # the driver died or restarted
                self.finger_client.stop_tracking_goal()
                return finish(SimStatus.INVALID_REQUEST, "driver finger action: %s" % gone,
                              self._reached(), server.set_aborted)
            if rospy.get_time() > deadline:
                self.finger_client.cancel_goal()
                return finish(SimStatus.INVALID_REQUEST, "the driver did not end the finger goal "
                              "in %.1f s (cancelled)" % self.p.finger_timeout, self._reached(),
                              server.set_aborted)
        state, reply = self.finger_client.get_state(), self.finger_client.get_result()
        reached = (counts_to_closure([getattr(reply.fingers, f) for f in FINGER_FIELDS])
                   if reply is not None else self._reached())
        shown = np.round(reached, 1).tolist()
        if state == GoalStatus.SUCCEEDED:
            return finish(SimStatus.SUCCESS, "fingers at %s" % shown, reached, server.set_succeeded)
        if state == GoalStatus.ABORTED:     # kinova-ros ends a stalled finger goal aborted
            return finish(SimStatus.STALLED, "fingers stopped at %s before the goal (the driver "
                          "aborted the goal: stall)" % shown, reached, server.set_succeeded)
        if state == GoalStatus.PREEMPTED:
            return finish(SimStatus.PREEMPTED, "the driver preempted the finger goal", reached,
                          server.set_preempted)
        return finish(SimStatus.INVALID_REQUEST, "the driver ended the finger goal %s"
                      % GOAL_STATES.get(state, state), reached, server.set_aborted)

    def _reached(self):
        with self.lock:
            return self.closure if self.closure is not None else np.zeros(3)


def main():
    rospy.init_node("kinova_adapter")
    try:
        adapter = KinovaAdapter(read_params(KinovaAdapterParams))
    except (ValueError, RuntimeError) as e:
        rospy.logfatal("kinova_adapter: %s" % e)
        raise SystemExit(1)
    adapter.spin()
