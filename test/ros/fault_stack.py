"""What the fault rostests (rt_fault_manager.py, rt_fault_tracker.py, rt_fault_servo.py) share: the simulated
stack's services and /grasp action, the grasp state and the arm's joint speeds recorded with
their stamps, a wait on sim time and a fresh bottle on the table."""
import threading
import unittest

import actionlib
import rospy
from sensor_msgs.msg import JointState

from vs_grasping.msg import GraspObjectAction, GraspState
from vs_grasping.srv import ResetSim, SpawnObject

ARM = ["j2s6s300_joint_%d" % i for i in range(1, 7)]


class FaultStackCase(unittest.TestCase):
    node_name = "rt_fault"

    @classmethod
    def setUpClass(cls):
        rospy.init_node(cls.node_name)
        for srv in ("sim/reset", "sim/spawn_object"):
            rospy.wait_for_service(srv, timeout=300)
        cls.reset = rospy.ServiceProxy("sim/reset", ResetSim)
        cls.spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
        cls.action = actionlib.SimpleActionClient("grasp", GraspObjectAction)
        assert cls.action.wait_for_server(rospy.Duration(300)), "grasp action not available"
        cls.state, cls.speeds, cls.lock = "", [], threading.Lock()
        rospy.Subscriber("grasp_manager/state", GraspState, cls._on_state, queue_size=50)
        rospy.Subscriber("/joint_states", JointState, cls._on_joints, queue_size=50)

    @classmethod
    def _on_state(cls, msg):
        cls.state = msg.state

    @classmethod
    def _on_joints(cls, msg):
        if all(n in msg.name for n in ARM) and len(msg.velocity):
            with cls.lock:
                cls.speeds.append((msg.header.stamp.to_sec(), max(
                    abs(msg.velocity[msg.name.index(n)]) for n in ARM)))

    def speed_now(self):
        """rad/s, the largest arm joint speed of the latest joint state (0 before any)."""
        with self.lock:
            return self.speeds[-1][1] if self.speeds else 0.0

    def wait_for(self, predicate, timeout):
        """predicate() once it holds or `timeout` s of sim time passed."""
        deadline = rospy.get_time() + timeout
        while not predicate() and rospy.get_time() < deadline and not rospy.is_shutdown():
            rospy.sleep(0.01)
        return predicate()

    def place_bottle(self):
        self.assertEqual(self.reset(arm_pose="", arm_positions=[], remove_objects=True)
                         .status.code, 0)
        self.assertEqual(self.spawn(object_id="water_bottle", name="", x=0.0, y=0.10,
                                    yaw=0.0).status.code, 0)
        rospy.sleep(1.0)
