"""calibrate_arm_mount: measure the arm-to-camera error from the wrist tags (issue 17).

    rosrun vs_grasping calibrate_arm_mount [--poses N] [--out FILE] [--execute] [--head-pan RAD]

With the robot (simulated or real), `robot_description` (the believed model) and marker_tracker
running: plans N wrist poses around the `ready` pose (planning.calibration_poses: collision-free,
hand above --min-hand-height, a whole tag plate facing the camera at the fixed head pan, well
spread), and with --execute moves the arm through them (a joint move to each whose straight joint
path the collision checker accepts), records at each the believed forward kinematics (arm root ->
hand_tool) and the tracked hand pose in the camera frame (the median of up to --samples OK
measurements after --settle s, at least half of them within --sample-timeout s), and solves the camera-to-arm transform (robot.arm_calibration).
Prints one JSON object: arm_mount_error_estimate [x, y, z, roll, pitch, yaw] (m, rad, the
convention of arm_mount_error), arm_mount_correction (what the launch files' arm_mount_correction:=
FILE applies: the inverse of the estimate composed with the correction the model already had,
arm_mount_correction_before), residual_mm_median, residual_mm_max, poses_used, poses_rejected,
duration (s of ROS time, sim time in simulation, from the first move to the solve), code,
message; --out FILE writes the estimate and the correction as YAML strings "x y z roll pitch yaw". Without
--execute it prints the plan and moves nothing. Exit status 0 on success, 1 when the
calibration failed, 2 on bad arguments.

What it measures: one camera -> arm root transform. A camera mount error folds into the arm's
(README "Calibration").
"""
import argparse
import json
import math
import sys

import numpy as np

DESCRIPTION = __doc__.split("\n\n")[1]


def parse_args(argv):
    p = argparse.ArgumentParser(prog="calibrate_arm_mount", description=DESCRIPTION)
    p.add_argument("--poses", type=int, default=12, help="wrist poses to visit (>= 6)")
    p.add_argument("--out", default="", help="YAML file for the arm_mount_error found")
    p.add_argument("--execute", action="store_true", help="move the arm (else only plan)")
    p.add_argument("--head-pan", type=float, default=math.nan,
                   help="rad, the head's pan while calibrating (default: towards the hand)")
    p.add_argument("--spread", type=float, default=0.5, help="rad, joint offsets around ready")
    p.add_argument("--min-hand-height", type=float, default=0.85,
                   help="m, the hand above base_link's floor (clear of the table)")
    p.add_argument("--settle", type=float, default=0.8, help="s after each move")
    p.add_argument("--samples", type=int, default=5, help="tracked poses averaged per pose")
    p.add_argument("--sample-timeout", type=float, default=8.0,
                   help="s (ROS time) to collect them; at least half are needed")
    p.add_argument("--seed", type=int, default=0, help="draws of the pose plan")
    args = p.parse_args(argv)
    if args.poses < 6 or args.samples < 1 or not 0.05 <= args.spread <= 1.5:
        p.error("need --poses >= 6, --samples >= 1 and --spread in [0.05, 1.5] rad")
    return args


def main(argv=None):
    import rospy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from vs_grasping.atomic_file import write_text
    from vs_grasping.msg import HandTracking
    from vs_grasping.nodes.manipulation import KinovaManipulation
    from vs_grasping.nodes.ros_io import pose_to_matrix
    from vs_grasping.planning.calibration_poses import plan_calibration_poses
    from vs_grasping.planning.collision import ArmCollisionChecker
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.planning.pregrasp import PregraspConfig, PregraspSelector
    from vs_grasping.robot import arm_calibration as cal
    from vs_grasping.robot.camera import CameraIntrinsics
    from vs_grasping.robot.chain import fixed_transform
    from vs_grasping.robot.names import (ARM_ROOT_FRAME, BASE_FRAME,
                                         CAMERA_OPTICAL_FRAME, HAND_FRAME, HEAD_JOINT)
    from vs_grasping.robot.poses import load_named_poses

    args = parse_args(rospy.myargv(sys.argv if argv is None else argv)[1:])
    rospy.init_node("calibrate_arm_mount")
    urdf = rospy.get_param("robot_description")
    selector = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(),
                                checker=ArmCollisionChecker(urdf))
    ready = np.asarray(load_named_poses()["ready"], float)
    pan = args.head_pan if math.isfinite(args.head_pan) else \
        selector.head.pan_towards(selector.kin.fk(ready)[:3, 3], 0.0)
    plan = plan_calibration_poses(selector, ready, args.poses, pan, args.min_hand_height,
                                  args.spread, rng_seed=args.seed)
    rospy.loginfo("calibrate_arm_mount: head pan %+.2f rad; %s", pan, plan.message)
    if not args.execute:
        print(json.dumps({"head_pan": pan, "plan": plan.message,
                          "poses": [np.round(q, 4).tolist() for q in plan.poses]}))
        return 0 if len(plan.poses) >= 6 else 1

    arm = KinovaManipulation()
    head_pub = rospy.Publisher("head/pan_command", Float64, queue_size=1, latch=True)
    state = {"pan": None, "hands": []}

    def on_joints(msg):
        if HEAD_JOINT in msg.name:
            state["pan"] = msg.position[msg.name.index(HEAD_JOINT)]

    def on_hand(msg):
        if msg.code == HandTracking.OK:
            state["hands"].append((msg.header.stamp.to_sec(), pose_to_matrix(msg.pose)))
    rospy.Subscriber("/joint_states", JointState, on_joints, queue_size=1)
    rospy.Subscriber("marker_tracker/status", HandTracking, on_hand, queue_size=10)
    head_pub.publish(Float64(pan))
    arm_kin = ArmKinematics(urdf, root=ARM_ROOT_FRAME, tip=HAND_FRAME)
    camera_kin = ArmKinematics(urdf, root=BASE_FRAME, tip=CAMERA_OPTICAL_FRAME)

    t_start = rospy.get_time()                 # sim time when simulated (the goal: <= 90 s)
    out = arm.go_to_pose("ready")
    if not out.success:
        return report({"code": -10, "message": "the arm did not reach 'ready': %s" % out.message})
    arm_poses, observed, skipped = [], [], []
    q_now = arm.joint_positions()
    for i, q in enumerate(plan.poses):
        if not selector.checker.edge_valid(q_now, q):
            skipped.append((i, "joint path collides"))
            continue
        out = arm.go_to_joints(q)
        if not out.success:
            skipped.append((i, out.message))
            continue
        rospy.sleep(args.settle)
        t0 = rospy.get_time()
        state["hands"] = []
        # a loaded machine's tracker keeps up with fewer images per sim second: wait longer
        # rather than skip the pose, and take what came (half the samples at least)
        while len(state["hands"]) < args.samples and rospy.get_time() - t0 < args.sample_timeout:
            rospy.sleep(0.05)
        hands = [h for t, h in state["hands"] if t >= t0 - 0.01]
        q_now = arm.joint_positions()
        if len(hands) < max(1, (args.samples + 1) // 2):
            skipped.append((i, "%d tag poses in %.0f s" % (len(hands), args.sample_timeout)))
            continue
        arm_poses.append(arm_kin.fk(q_now))
        observed.append(cal.average_pose(hands[:args.samples]))
        rospy.loginfo("calibrate_arm_mount: pose %d of %d measured", i + 1, len(plan.poses))
    arm.go_to_pose("ready")
    res = cal.solve_arm_calibration(arm_poses, observed)
    result = {"code": res.code, "message": res.message, "head_pan": pan,
              "duration": rospy.get_time() - t_start,
              "poses_planned": len(plan.poses), "poses_measured": len(arm_poses),
              "poses_skipped": ["%d: %s" % s for s in skipped],
              "poses_used": len(res.used), "poses_rejected": res.rejected}
    if res.success:
        base_T_cam = camera_kin.fk(np.array([state["pan"] if state["pan"] is not None else pan]))
        error = cal.mount_error(fixed_transform(urdf, BASE_FRAME, ARM_ROOT_FRAME), base_T_cam,
                                res.camera_T_arm_root)
        result.update({"arm_mount_error_estimate": [round(float(v), 5) for v in error],
                       "residual_mm_median": float(np.median(res.residual_mm)),
                       "residual_mm_max": float(np.max(res.residual_mm))})
        current = cal.model_correction(urdf)     # the correction this model was loaded with
        correction = cal.mount_correction(error, current)
        result["arm_mount_correction_before"] = [round(float(v), 5) for v in current]
        result["arm_mount_correction"] = [round(float(v), 5) for v in correction]
        if args.out:
            write_text(args.out, "# calibrate_arm_mount: %s\n"
                       "# arm_mount_error: the believed arm root is the measured one moved by this\n"
                       "arm_mount_error: \"%s\"\n"
                       "# arm_mount_correction: the launch files' arm_mount_correction:=THIS_FILE\n"
                       "# puts the believed arm root on the measured one (it replaces the\n"
                       "# correction the model had, if any: the two are composed here)\n"
                       "arm_mount_correction: \"%s\"\n" % (
                           res.message, " ".join("%.5f" % v for v in error),
                           " ".join("%.5f" % v for v in correction)))
            result["out"] = args.out
    return report(result)


def report(result):
    print(json.dumps(result))
    return 0 if result.get("code") == 0 else 1


def run():
    sys.exit(main())
