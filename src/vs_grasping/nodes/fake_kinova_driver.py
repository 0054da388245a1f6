"""fake_kinova_driver: kinova-ros's driver interface on top of the simulator, for tests without
hardware. Start it as `<robot_prefix>driver` (launch/sim_kinova.launch does), so its private
names are the real driver's:

  ~in/joint_velocity                kinova_msgs/JointVelocity in, deg/s. Like the arm's DSP, each
                                    command drives the arm for one 10 ms cycle (FIFO of
                                    ~command_buffer): streamed at 100 Hz the arm reaches the
                                    commanded speed, at 50 Hz half of it, and it stops one cycle
                                    after the commands stop (robot.kinova.DspCommandBuffer)
  ~out/joint_state                  sensor_msgs/JointState, every ~status_interval_seconds: rad,
                                    rad/s, <prefix>joint_1..6, fingers at counts x 80/6800 deg,
                                    tips 0 (as kinova-ros publishes them)
  ~out/joint_angles                 kinova_msgs/JointAngles, deg, same interval
  ~out/finger_position              kinova_msgs/FingerPosition, counts 0..6800, same interval
  ~fingers_action/finger_positions  kinova_msgs/SetFingersPosition action, counts (clipped to
                                    0..6800 as the arm does); a stall (the simulator's STALLED)
                                    ends the goal ABORTED, as kinova-ros does
  ~joints_action/joint_angles       kinova_msgs/ArmJointAngles action, deg, moved at the
                                    driver's jointSpeedLimitParameter1/2 (deg/s)
  head/joint_states                 the simulator's ~head_joints, as the head's own driver would

The simulator side is pybullet_bridge's interface, remapped under sim/ by sim_kinova.launch:
sim/arm/joint_velocity_command, sim/arm/follow_joint_trajectory, sim/arm/finger_positions,
/sim/joint_states. Parameters: robot.kinova.FakeKinovaDriverParams.
"""
import threading

import numpy as np
import rospy
import actionlib
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg, JointTrajectoryPoint

from kinova_msgs.msg import (ArmJointAnglesAction, ArmJointAnglesResult, FingerPosition,
                             JointAngles, JointVelocity, SetFingersPositionAction,
                             SetFingersPositionResult)
from vs_grasping.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryGoal,
                             SetFingerPositionsAction, SetFingerPositionsGoal, SimStatus)
from vs_grasping.nodes.kinova_adapter import from_msg, to_msg
from vs_grasping.nodes.ros_io import GoalWatch, read_params
from vs_grasping.robot.fingers import angle_to_closure
from vs_grasping.robot.kinova import (FINGER_COUNTS_CLOSED, FINGER_FIELDS, DspCommandBuffer,
                                      FakeKinovaDriverParams, closure_to_counts, counts_to_closure,
                                      deg_to_rad, from_kinova_joints, rad_to_deg, select_joints,
                                      stack_to_driver_state, to_kinova_joints)
from vs_grasping.robot.names import ARM_JOINTS, FINGER_JOINTS
from vs_grasping.robot.trajectory import JointTrajectory

SIM_VELOCITY = "sim/arm/joint_velocity_command"
SIM_TRAJECTORY = "sim/arm/follow_joint_trajectory"
SIM_FINGERS = "sim/arm/finger_positions"
SIM_JOINT_STATES = "/sim/joint_states"
POLL = 0.02     # s, between two checks of a running goal
BACKLOG_WARNING = 10   # queued velocity commands (0.1 s of motion) that make the driver warn


def finger_msg(counts):
    return FingerPosition(**dict(zip(FINGER_FIELDS, [float(c) for c in counts])))


class FakeKinovaDriver:
    def __init__(self, p: FakeKinovaDriverParams):
        self.p, self.names = p, p.names
        self.lock = threading.Lock()
        self.dsp = DspCommandBuffer(p.command_buffer)
        self.sim_state = None
        self.last_stamp = rospy.Time(0)
        self.position_goal = False      # a joint_angles goal moves the arm (velocity ignored)
        self.sim_vel_pub = rospy.Publisher(SIM_VELOCITY, JointState, queue_size=10, tcp_nodelay=True)
        self.js_pub = rospy.Publisher("~out/joint_state", JointState, queue_size=10)
        self.angles_pub = rospy.Publisher("~out/joint_angles", JointAngles, queue_size=10)
        self.fingers_pub = rospy.Publisher("~out/finger_position", FingerPosition, queue_size=10)
        self.head_pub = rospy.Publisher("head/joint_states", JointState, queue_size=10)
        self.sim_traj = actionlib.SimpleActionClient(SIM_TRAJECTORY, FollowJointTrajectoryAction)
        self.sim_fingers = actionlib.SimpleActionClient(SIM_FINGERS, SetFingerPositionsAction)
        for client in (self.sim_traj, self.sim_fingers):
            if not client.wait_for_server(rospy.Duration(120.0)):
                raise RuntimeError("simulator action %s not available" % client.action_client.ns)
        rospy.Subscriber(SIM_JOINT_STATES, JointState, self._on_sim_state, queue_size=10,
                         tcp_nodelay=True)
        rospy.Subscriber("~in/joint_velocity", JointVelocity, self._on_velocity, queue_size=100,
                         tcp_nodelay=True)
        self.finger_server = actionlib.SimpleActionServer(
            "~fingers_action/finger_positions", SetFingersPositionAction, self._execute_fingers,
            auto_start=False)
        self.angles_server = actionlib.SimpleActionServer(
            "~joints_action/joint_angles", ArmJointAnglesAction, self._execute_angles,
            auto_start=False)
        self.finger_server.start()
        self.angles_server.start()
        rospy.Timer(rospy.Duration(p.status_interval_seconds), self._publish_status)
        rospy.loginfo("fake_kinova_driver: %s on the simulator, status every %.3f s",
                      p.robot_prefix, p.status_interval_seconds)

    # ------------------------------------------------------------------ state
    def _on_sim_state(self, msg):
        state = from_msg(msg)
        with self.lock:
            self.sim_state = state
        head = select_joints(state, self.p.head_joints) if self.p.head_joints else None
        if head is not None:
            self.head_pub.publish(to_msg(head, msg.header.stamp))

    def _publish_status(self, _event):
        with self.lock:
            state = self.sim_state
        driver = stack_to_driver_state(state, self.names) if state is not None else None
        stamp = rospy.Time.now()
        if driver is None or stamp == self.last_stamp:     # a late timer's catch-up: same time
            return
        self.last_stamp = stamp
        self.js_pub.publish(to_msg(driver, stamp))
        self.angles_pub.publish(JointAngles(**to_kinova_joints(rad_to_deg(driver.position[:6]))))
        self.fingers_pub.publish(finger_msg(self._finger_counts(state)))

    def _finger_counts(self, state):
        idx = [state.name.index(n) for n in FINGER_JOINTS]
        return closure_to_counts(angle_to_closure([state.position[i] for i in idx]))

    def _arm(self):
        with self.lock:
            state = self.sim_state
        if state is None:
            return None
        return np.array([state.position[state.name.index(n)] for n in ARM_JOINTS])

    # ------------------------------------------------------------------ velocity (the DSP)
    def _on_velocity(self, msg):
        with self.lock:
            if not self.position_goal:
                self.dsp.push(from_kinova_joints(msg))

    def spin(self):
        rate = rospy.Rate(1.0 / self.dsp.period)
        while not rospy.is_shutdown():
            with self.lock:
                v = None if self.position_goal else self.dsp.cycle(rospy.get_time())
                backlog = len(self.dsp)
            if backlog > BACKLOG_WARNING:
                rospy.logwarn_throttle(5.0, "fake_kinova_driver: %d joint velocity commands queued "
                                       "(the arm runs %.2f s behind them: more than 100 Hz "
                                       "streamed)" % (backlog, backlog * self.dsp.period))
            if v is not None:
                self.sim_vel_pub.publish(JointState(name=list(ARM_JOINTS),
                                                    velocity=deg_to_rad(v).tolist()))
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break

    # ------------------------------------------------------------------ fingers
    def _execute_fingers(self, goal):
        server, result = self.finger_server, SetFingersPositionResult()
        counts = np.array([getattr(goal.fingers, f) for f in FINGER_FIELDS], dtype=float)
        if not np.all(np.isfinite(counts)):
            result.fingers = finger_msg(np.zeros(3))
            server.set_aborted(result, "finger goal not finite")
            return
        counts = np.clip(counts, 0.0, FINGER_COUNTS_CLOSED)
        self.sim_fingers.send_goal(SetFingerPositionsGoal(positions=counts_to_closure(counts).tolist()))
        watch = GoalWatch(self.sim_fingers)
        while not self.sim_fingers.wait_for_result(rospy.Duration(POLL)):
            if server.is_preempt_requested() or rospy.is_shutdown():
                self.sim_fingers.cancel_goal()
                self.sim_fingers.wait_for_result(rospy.Duration(2.0))
                result.fingers = finger_msg(self._reached())
                server.set_preempted(result)
                return
            gone = watch.gone()
            if gone:                  # the simulator died: kinova-ros aborts the goal
                self.sim_fingers.stop_tracking_goal()
                result.fingers = finger_msg(self._reached())
                server.set_aborted(result, "simulator finger action: %s" % gone)
                return
        reply = self.sim_fingers.get_result()
        code = reply.status.code if reply is not None else SimStatus.INVALID_REQUEST
        result.fingers = finger_msg(closure_to_counts(reply.positions) if reply is not None
                                    else self._reached())
        if code == SimStatus.SUCCESS:
            server.set_succeeded(result)
        elif code == SimStatus.PREEMPTED:
            server.set_preempted(result)
        else:       # STALLED: kinova-ros aborts a stalled finger goal; refusals abort too
            server.set_aborted(result, reply.status.message if reply is not None else "no result")

    def _reached(self):
        with self.lock:
            state = self.sim_state
        return self._finger_counts(state) if state is not None else np.zeros(3)

    # ------------------------------------------------------------------ joint angles
    def _execute_angles(self, goal):
        server, result = self.angles_server, ArmJointAnglesResult()
        q0 = self._arm()
        target = deg_to_rad(from_kinova_joints(goal.angles))
        if q0 is None or not np.all(np.isfinite(target)):
            result.angles = JointAngles(**to_kinova_joints(rad_to_deg(q0 if q0 is not None
                                                                      else np.zeros(6))))
            server.set_aborted(result, "no joint states yet" if q0 is None else "goal not finite")
            return
        # the driver's speed limits are the motion's peak speed (the cubic peaks at 1.5 x mean)
        traj = JointTrajectory.linear(q0, target, deg_to_rad(self.p.joint_angle_speeds()))
        msg = JointTrajectoryMsg(joint_names=list(ARM_JOINTS))
        for t, q in zip(traj.times, traj.positions):
            msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=[0.0] * 6,
                                                   time_from_start=rospy.Duration(float(t))))
        with self.lock:
            self.position_goal = True
            self.dsp.clear()
        try:
            self.sim_traj.send_goal(FollowJointTrajectoryGoal(
                trajectory=msg, goal_tolerance=float(deg_to_rad(self.p.joint_angles_tolerance))))
            preempted, gone, watch = False, "", GoalWatch(self.sim_traj)
            while not self.sim_traj.wait_for_result(rospy.Duration(POLL)):
                if server.is_preempt_requested() or rospy.is_shutdown():
                    self.sim_traj.cancel_goal()
                    self.sim_traj.wait_for_result(rospy.Duration(2.0))
                    preempted = True
                    break
                gone = watch.gone()
                if gone:              # the simulator died
                    self.sim_traj.stop_tracking_goal()
                    break
        finally:
            with self.lock:
                self.position_goal = False
        q = self._arm()
        result.angles = JointAngles(**to_kinova_joints(rad_to_deg(q)))
        if preempted:
            server.set_preempted(result)
        elif gone:
            server.set_aborted(result, "simulator trajectory action: %s" % gone)
        elif self.sim_traj.get_state() == GoalStatus.SUCCEEDED:
            server.set_succeeded(result)
        else:
            reply = self.sim_traj.get_result()
            server.set_aborted(result, reply.status.message if reply is not None else "no result")


def main():
    rospy.init_node("j2s6s300_driver")
    try:
        driver = FakeKinovaDriver(read_params(FakeKinovaDriverParams))
    except (ValueError, RuntimeError) as e:
        rospy.logfatal("fake_kinova_driver: %s" % e)
        raise SystemExit(1)
    driver.spin()
