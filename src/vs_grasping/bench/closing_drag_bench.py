"""Closing-drag bench (ROS-free, simulator contact physics): how far the closing fingers move the
object, as a function of where `hand_tool` stands along the approach relative to the planned
grasp.

For each object (the five benchmark objects and the three evaluation-only ones) and yaw, at one
table position: the pregrasp chosen as bench_grasp_hold chooses it (the true object point, the
true plane, the shape measured from the object's synthetic map voxels), the arm placed at the
pregrasp and moved straight to the grasp shifted by `depth` m along the approach (negative =
short of the planned grasp, towards the robot), the fingers closed, the hand lifted. Per depth:
the object's horizontal displacement while the fingers closed, along the approach's horizontal
direction (negative = towards the palm and the robot) and across it (+ = to the left), how far
the open hand pushed it on the way in, and whether it was held (rose by lift - 2 cm, fingers
not closed on nothing).

Why: the planned grasp puts `hand_tool` at the object's centre, while the fingers close around a
point ahead of `hand_tool`; an object off that point is dragged while they close.

Usage: python3 -m vs_grasping.bench.closing_drag_bench [--objects a,b] [--yaws 0]
       [--depths -0.02,-0.01,0,0.01] [--out file.json]
"""
import argparse
import json
import sys

import numpy as np

from vs_grasping.bench.grasp_hold_bench import ALL_OBJECTS, _move, plan_on_synthetic_map


def drag_trial(sim, selector, choice, object_id, gx, gy, yaw, depth, lift=0.03):
    """(drag along the approach m, drag across m, held): the hand moved `depth` m along the
    approach beyond the planned grasp."""
    kin = selector.kin
    sim.reset(arm_positions=choice.q_pregrasp, remove_objects=True)
    sim.run(0.2)
    sim.spawn_object(object_id, gx, gy, yaw=yaw)
    sim.run(0.2)
    base_inv = np.linalg.inv(sim.world_T_base())
    p0 = (base_inv @ sim.body_pose(object_id))[:3, 3]
    a = choice.grasp_pose[:3, 2]
    a_h = a[:2] / max(np.linalg.norm(a[:2]), 1e-9)
    target = choice.grasp_pose.copy()
    target[:3, 3] += depth * a
    q = choice.q_pregrasp
    for s in np.linspace(0.0, 1.0, 6)[1:]:
        pose = choice.pregrasp_pose.copy()
        pose[:3, 3] = (1 - s) * choice.pregrasp_pose[:3, 3] + s * target[:3, 3]
        q = kin.ik(pose, seed=q).q
        _move(sim, kin, q)
    p1 = (base_inv @ sim.body_pose(object_id))[:3, 3]
    sim.set_fingers([100.0, 100.0, 100.0])
    sim.run(1.5)
    closures = sim.finger_positions().copy()
    p2 = (base_inv @ sim.body_pose(object_id))[:3, 3]
    up = target.copy()
    up[2, 3] += lift
    _move(sim, kin, kin.ik(up, seed=q).q)
    sim.run(0.5)
    rise = float((base_inv @ sim.body_pose(object_id))[2, 3] - p0[2])
    d = (p2 - p1)[:2]
    return (float(d @ a_h), float(d @ np.array([-a_h[1], a_h[0]])),
            bool(rise >= lift - 0.02 and max(closures) < 90.0), float(np.linalg.norm((p1 - p0)[:2])))


def run(objects=ALL_OBJECTS, yaws=(0.0,), depths=(-0.02, -0.015, -0.01, -0.005, 0.0, 0.005),
        grid=(0.0, 0.10), resolution=0.015, log=None):
    from vs_grasping.planning.pregrasp import HorizontalPlane, PregraspConfig, PregraspSelector
    from vs_grasping.robot.camera import CameraIntrinsics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator
    urdf = load_robot_urdf()
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    selector = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(ik_time_budget=1.0),
                                seeds=[load_named_poses()["ready"]])
    table = sim.config.table.height
    plane = HorizontalPlane(table)
    out = {}
    try:
        for oid in objects:
            for yaw in yaws:
                choice, shape, centre = plan_on_synthetic_map(sim, selector, plane, table, oid,
                                                              grid, yaw, resolution)
                key = "%s yaw %.1f" % (oid, yaw)
                if not choice.success:
                    out[key] = {"error": choice.message}
                    continue
                # where the planned grasp puts hand_tool relative to the true axis (m, along a)
                a = choice.grasp_pose[:3, 2]
                a_h = a[:2] / np.linalg.norm(a[:2])
                rows = {}
                for depth in depths:
                    along, across, held, pre = drag_trial(sim, selector, choice, oid, *grid,
                                                          yaw, depth)
                    rows["%+.3f" % depth] = {"drag_along_mm": round(1000 * along, 1),
                                             "drag_across_mm": round(1000 * across, 1),
                                             "held": held,
                                             "pushed_before_closing_mm": round(1000 * pre, 1)}
                    if log:
                        log("%s depth %+.3f: %s" % (key, depth, rows["%+.3f" % depth]))
                out[key] = {"grasp_minus_axis_along_mm": round(
                    1000 * float((choice.grasp_pose[:2, 3] - centre) @ a_h), 1),
                    "shape": shape.message, "rule": choice.message[:60], "depths": rows}
    finally:
        sim.close()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default=",".join(ALL_OBJECTS))
    ap.add_argument("--yaws", default="0")
    ap.add_argument("--depths", default="-0.02,-0.015,-0.01,-0.005,0,0.005")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    res = run([o for o in args.objects.split(",") if o],
              tuple(float(v) for v in args.yaws.split(",")),
              tuple(float(v) for v in args.depths.split(",")),
              log=lambda m: print(m, file=sys.stderr, flush=True))
    text = json.dumps(res, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
