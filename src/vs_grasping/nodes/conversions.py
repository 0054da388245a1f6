"""ROS message <-> numpy conversions used by the nodes."""
from geometry_msgs.msg import Point, Pose, Quaternion

from vs_grasping.robot.geometry import matrix_to_position_quaternion, position_quaternion_to_matrix


def matrix_to_pose(m):
    """geometry_msgs/Pose of a 4x4 transform (m)."""
    p, q = matrix_to_position_quaternion(m)
    return Pose(position=Point(*p.tolist()), orientation=Quaternion(*q.tolist()))


def pose_to_matrix(pose):
    o, p = pose.orientation, pose.position
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])
