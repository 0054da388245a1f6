"""demo_motion: a scripted run of the simulated robot for `make demo`.

Spawns a water bottle, moves the arm through named poses, opens and closes the fingers, sweeps the
head, saves the head camera's image and prints a summary. Exits non-zero if any step fails.

Parameters: ~out_dir (str): where `head_camera.png` and `demo_result.json` are written.
"""
import os
import sys
import time

import rospy
from sensor_msgs.msg import Image
from std_msgs.msg import Float64

from vs_grasping.atomic_file import write_json
from vs_grasping.nodes.manipulation import KinovaManipulation
from vs_grasping.nodes.ros_io import rgb_from_image
from vs_grasping.srv import ResetSim, SpawnObject


def main():
    rospy.init_node("demo_motion")
    out_dir = rospy.get_param("~out_dir", "/tmp/vs_grasping_demo")
    os.makedirs(out_dir, exist_ok=True)
    wall0 = time.monotonic()
    for srv in ("sim/reset", "sim/spawn_object"):
        rospy.wait_for_service(srv, timeout=60.0)
    spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
    rospy.ServiceProxy("sim/reset", ResetSim)(arm_pose="resting", remove_objects=True)
    reply = spawn(object_id="water_bottle", name="", x=0.0, y=0.10, yaw=0.0)
    rospy.loginfo("demo: %s", reply.status.message)
    arm = KinovaManipulation()
    head = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)

    steps = [("go_to_pose('ready')", lambda: arm.go_to_pose("ready")),
             ("close_gripper()", arm.close_gripper),
             ("open_gripper()", arm.open_gripper),
             ("move_eef_relative(0, 0, 0.05)", lambda: arm.move_eef_relative(0.0, 0.0, 0.05)),
             ("go_to_pose('resting')", lambda: arm.go_to_pose("resting"))]
    failures = 0
    for label, step in steps:
        t0 = rospy.get_time()
        outcome = step()
        failures += not outcome.success
        rospy.loginfo("demo: %-32s %s (code %d, %.1f s sim): %s", label,
                      "ok" if outcome.success else "FAILED", outcome.code,
                      rospy.get_time() - t0, outcome.message)

    for pan in (-0.6, 0.6, 0.0):       # head sweep, as before building a map
        head.publish(Float64(pan))
        rospy.sleep(1.2)
    rospy.loginfo("demo: head sweep done")

    msg = rospy.wait_for_message("camera/rgb/image_raw", Image, timeout=10.0)
    rgb = rgb_from_image(msg)
    import cv2
    path = os.path.join(out_dir, "head_camera.png")
    cv2.imwrite(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    rospy.loginfo("demo: head camera image saved to %s", path)
    summary = {"success": failures == 0, "steps_ok": len(steps) - failures, "steps": len(steps),
               "sim_time_s": rospy.get_time(), "wall_time_s": time.monotonic() - wall0,
               "image": path}
    write_json(os.path.join(out_dir, "demo_result.json"), summary, indent=1)   # whole or none
    print("demo: %d of %d steps ok, %.1f s sim, %.1f s wall; image %s"
          % (summary["steps_ok"], len(steps), summary["sim_time_s"], summary["wall_time_s"], path))
    rospy.signal_shutdown("demo finished")
    sys.exit(1 if failures else 0)
