"""demo_grasp: the client of `make demo`: one grasp through /grasp_object, result to a file.

Waits for the stack, asks it to grasp an object of ~object_class, prints the reply and the
episode plot's path, writes ~out_dir/demo_result.json (the reply's fields), and exits 0 on
SUCCESS, 1 otherwise (so the launch, and make, fail visibly).
Parameters (private, read once, validated: DemoParams): ~out_dir, ~object_class, ~timeout.
"""
import os
from dataclasses import dataclass

import rospy

from vs_grasping.atomic_file import copy_file, write_json
from vs_grasping.nodes.ros_io import read_params
from vs_grasping.srv import GraspObject


@dataclass
class DemoParams:
    out_dir: str = "/tmp/vs_grasping_demo"    # demo_result.json, the episode log and plot (~ ok)
    object_class: str = "bottle"              # class to grasp
    timeout: float = 300.0                    # s of wall time to wait for /grasp_object


def main():
    rospy.init_node("demo_grasp")
    try:
        params = read_params(DemoParams)
    except ValueError as e:
        rospy.logfatal("demo_grasp: bad parameters: %s" % e)
        raise SystemExit(2)
    out_dir, object_class = os.path.expanduser(params.out_dir), params.object_class
    os.makedirs(out_dir, exist_ok=True)
    rospy.wait_for_service("grasp_object", timeout=params.timeout)
    rospy.sleep(2.0)                      # the scene loader places the object meanwhile
    rospy.loginfo("demo_grasp: grasping a %s", object_class)
    reply = rospy.ServiceProxy("grasp_object", GraspObject)(object_class=object_class)
    result = {k: getattr(reply, k) for k in reply.__slots__}
    result["recovery_log"] = list(result["recovery_log"])
    p = reply.object_position                       # geometry_msgs/Point -> [x, y, z], m
    result["object_position"] = [p.x, p.y, p.z]
    for key, name in (("log", "demo_episode.csv"), ("plot", "demo_episode.png")):
        if result[key] and os.path.exists(result[key]):
            copy_file(result[key], os.path.join(out_dir, name))
            result[key] = os.path.join(out_dir, name)
    write_json(os.path.join(out_dir, "demo_result.json"), result, indent=1)   # whole or none
    print("== grasp %s: %s (%s), final error %.4f m, %.1f s sim, %d recoveries\n== plot: %s"
          % (object_class, reply.code_name, reply.message, reply.final_error, reply.duration,
             reply.recoveries, result["plot"] or "(none)"), flush=True)
    rospy.signal_shutdown("done")
    raise SystemExit(0 if reply.success else 1)
