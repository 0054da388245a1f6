"""grasp_state_marker: grasp_manager/state as a text marker for RViz (grasp_stack.launch rviz:=true).

Subscribes grasp_manager/state (vs_grasping/GraspState), publishes ~text
(visualization_msgs/Marker, TEXT_VIEW_FACING, latched) in ~frame_id at ~position (m, default
above the table in front of the robot) with ~height (m, the letters' size); text from
executive.state_display.state_text. /diagnostics: "grasp_state_marker: state" (WARN while no
state has come).
"""
import rospy
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from vs_grasping import diagnostics as diag
from vs_grasping.executive.state_display import state_text
from vs_grasping.msg import GraspState
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params
from vs_grasping.robot.names import BASE_FRAME


def main():
    rospy.init_node("grasp_state_marker")
    frame = rospy.get_param("~frame_id", BASE_FRAME)
    position = [float(v) for v in rospy.get_param("~position", [0.5, 0.1, 1.3])]
    height = float(rospy.get_param("~height", 0.05))
    if len(position) != 3 or not 0.005 <= height <= 1.0:
        rospy.logfatal("grasp_state_marker: ~position must be 3 numbers (m), ~height in "
                       "[0.005, 1] m")
        raise SystemExit(2)
    pub = rospy.Publisher("~text", Marker, queue_size=1, latch=True)
    seen = {"n": 0}
    health = NodeDiagnostics(read_diagnostics_params())
    health.add("state", lambda: diag.Report(diag.OK, "%d states shown" % seen["n"]) if seen["n"]
               else diag.Report(diag.WARN, "no grasp_manager/state yet"))

    def on_state(msg):
        m = Marker(type=Marker.TEXT_VIEW_FACING, action=Marker.ADD, ns="grasp_state", id=0)
        m.header.frame_id, m.header.stamp = frame, rospy.Time(0)
        m.pose.position = Point(*position)
        m.pose.orientation.w = 1.0
        m.scale.z = height
        m.color = ColorRGBA(1.0, 1.0, 1.0, 1.0) if msg.active else ColorRGBA(0.7, 0.7, 0.7, 1.0)
        m.text = state_text(msg.active, msg.object_class, msg.state, msg.previous_state,
                            msg.previous_outcome, msg.message, msg.recoveries)
        pub.publish(m)
        seen["n"] += 1
    rospy.Subscriber("grasp_manager/state", GraspState, on_state, queue_size=5)
    rospy.spin()
