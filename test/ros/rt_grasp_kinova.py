#!/usr/bin/env python3
"""rostest node (test/ros/grasp_kinova.test): the bottle grasped end to end with the arm behind
the kinova-ros interface (sim_grasp.launch arm_interface:=kinova: kinova_adapter on
fake_kinova_driver on the simulator), through /grasp_object only and scored from ground truth
like rt_grasp.py's cases (whose helpers it reuses). It also checks that the arm really went
through the driver's interface: joint velocities streamed on /j2s6s300_driver/in/joint_velocity
during the grasp, and the close on the bottle ended the driver's finger goal ABORTED (kinova-ros's
stall), which the stack took as STALLED, a success.
"""
import os
import sys
import threading

import rospy
import rostest
from actionlib_msgs.msg import GoalStatus

from kinova_msgs.msg import JointVelocity, SetFingersPositionActionResult
from vs_grasping.msg import GraspState
from vs_grasping.srv import GetContacts

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rt_grasp import GraspCases  # noqa: E402  (the sibling rostest node's cases and helpers)

DRIVER = "/j2s6s300_driver"


class GraspThroughKinova(GraspCases):
    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.kinova_lock = threading.Lock()
        cls.finger_results, cls.velocity_commands = [], 0
        rospy.Subscriber(DRIVER + "/fingers_action/finger_positions/result",
                         SetFingersPositionActionResult, cls._on_finger_result, queue_size=10)
        rospy.Subscriber(DRIVER + "/in/joint_velocity", JointVelocity, cls._on_velocity,
                         queue_size=100)
        cls.contacts = rospy.ServiceProxy("sim/get_contacts", GetContacts)
        cls.resting_seen = False
        rospy.Subscriber("grasp_manager/state", GraspState, cls._on_kinova_state, queue_size=50)

    @classmethod
    def _on_kinova_state(cls, msg):
        if msg.state == "GO_TO_RESTING" and not cls.resting_seen:
            cls.resting_seen = True
            cls.contacts(bodies=[], clear=True)     # from here: what the move to rest touches

    @classmethod
    def _on_finger_result(cls, msg):
        with cls.kinova_lock:
            cls.finger_results.append(msg.status.status)

    @classmethod
    def _on_velocity(cls, _msg):
        with cls.kinova_lock:
            cls.velocity_commands += 1

    def test_bottle_through_the_kinova_interface(self):
        self.assert_grasped("water_bottle", "bottle", 0.0, 0.10)
        with self.kinova_lock:
            results, commands = list(self.finger_results), self.velocity_commands
        rospy.loginfo("kinova interface: %d joint velocity commands, finger goal results %s",
                      commands, results)
        touched = self.contacts(bodies=[], clear=False)
        rospy.loginfo("the move to rest touched: %s", sorted(set(zip(touched.robot_links,
                                                                    touched.bodies))))
        self.assertGreater(commands, 100, "the arm did not move through in/joint_velocity")
        self.assertIn(GoalStatus.ABORTED, results, "no finger goal ended in a stall (ABORTED)")
        self.assertIn(GoalStatus.SUCCEEDED, results, "no finger goal reached its goal (opening)")


# only this file's case: rt_grasp's own cases run in grasp_sim.test
for _name in [n for n in dir(GraspCases) if n.startswith("test_")]:
    setattr(GraspThroughKinova, _name, None)


if __name__ == "__main__":
    rostest.rosrun("vs_grasping", "rt_grasp_kinova", GraspThroughKinova)
