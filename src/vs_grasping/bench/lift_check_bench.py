"""Lift-check bench (ROS-free, simulator contact physics and camera): does LIFT_AND_LOWER tell a
lifted object from one that stayed on the table?

The grasp pipeline's own LiftAndLower state runs against SimLiftRobot, a GraspRobot over the
simulator and the object localizer's per-image work (perception.object_stream: the detector,
the localizer and its hand spheres from the hand's pose), the camera rendered at 15 Hz of sim
time. Per case, the tall mug (or another object) stands at the reference grid's (0, 0.10) with
a yaw; the pregrasp is chosen as bench_grasp_hold chooses it, the hand moved straight to the
grasp and the fingers closed; then:
  held:   nothing else (the grasp as planned);
  tipped: the mug laid on its side, its top towards the robot, its centre 6 cm nearer to the
          robot than where it stood, below the hand (raised 5 cm out of its way first), as a
          mug tipped over by the closing fingers; the fingers closed again;
  tipped_here: the same with its centre where it stood;
          with --rim the re-squeeze reports the closure of a hand resting on a tipped mug's rim
          (60/55/55, the wide_table #008/#011 reading) instead of the simulator's, so that only
          the camera can tell.
Truth (scoring only, never the state): the object rose at least half the lift.
Output: one JSON object: per case the state's outcome, its recovery line, the object's true
rise (m) and whether the verdict matches the truth.

  python3 -m vs_grasping.bench.lift_check_bench [--yaws 2.96,2.08] [--cases held,tipped] [--rim]
"""
import argparse
import json
import math
import time

import numpy as np

from vs_grasping.executive.grasp_states import (GraspConfig, GraspRobot, LiftAndLower,
                                                MotionOutcome, Observation, new_userdata)
from vs_grasping.executive.state_machine import ExecutionContext
from vs_grasping.sim.objects import OBJECTS

CAMERA_PERIOD = 1.0 / 15.0    # s of sim time between images (config/sim.yaml camera_rate)
RIM_CLOSURE = (60.0, 55.0, 55.0)   # fingers resting on a tipped mug's rim: short of empty


class SimLiftRobot(GraspRobot):
    """The calls LiftAndLower makes, over the simulator (base_link = the true one: no mount
    errors here) and an ObjectStream; `finger_reading` replaces the re-squeeze's closure."""

    def __init__(self, sim, kin, stream, geometry, hand_spheres, finger_reading=None):
        self.sim, self.kin, self.stream, self.geometry = sim, kin, stream, geometry
        self.hand_spheres, self.finger_reading = hand_spheres, finger_reading
        self.q = np.asarray(sim.arm_positions(), float)
        self.last_localization = ""        # the localizer's last status and message

    def believed_hand_position(self):
        return self.sim.link_pose_in_base("hand_tool")[:3, 3]

    def move_hand_relative(self, offset, ctx):
        from vs_grasping.robot.trajectory import JointTrajectory
        pose = self.sim.link_pose_in_base("hand_tool")
        pose[:3, 3] += np.asarray(offset, float)
        ik = self.kin.ik(pose, seed=self.q)
        if not ik.success:
            return MotionOutcome(False, "no IK")
        traj = JointTrajectory.linear(self.sim.arm_positions(), ik.q, self.kin.max_velocity * 0.3)
        self.sim.follow_trajectory(traj)
        self.sim.run(traj.duration + 0.05)
        self.q = ik.q
        return MotionOutcome(True, "")

    def set_fingers(self, closure, ctx):
        self.sim.set_fingers([closure] * 3)
        self.sim.run(1.5)
        reading = tuple(float(v) for v in self.sim.finger_positions())
        if closure > 0.0 and self.finger_reading is not None:
            reading = tuple(self.finger_reading)
        return MotionOutcome(True, "", reading)

    def start_localizer(self, object_class):
        self.stream.set_target(object_class)

    def stop_localizer(self):
        self.stream.set_target("")

    def observe_target(self, ctx, frames, timeout, near=None, radius=math.inf):
        from vs_grasping.perception import localizer as loc
        t0, seen = self.sim.time, []
        while self.sim.time - t0 < timeout and len(seen) < frames:
            self.sim.run(CAMERA_PERIOD)
            rgb, depth, _ = self.sim.render()
            cam = self.sim.camera_pose()
            hand = loc.hand_spheres(np.linalg.inv(cam) @ self.sim.hand_tool_pose(),
                                    self.hand_spheres)
            base_cam = self.sim.link_pose_in_base("camera_rgb_optical_frame")
            r = self.stream.process((rgb, depth), self.geometry, self.sim.time, hand=hand,
                                    base_from_camera=base_cam).localization
            self.last_localization = "%s: %s" % (r.status_name, r.message)
            if r.status != loc.DETECTED or r.point is None:
                continue
            p = base_cam[:3, :3] @ r.point + base_cam[:3, 3]
            if near is None or np.hypot(*(p - np.asarray(near))[:2]) <= radius:
                seen.append(p)
        return Observation(np.median(seen, axis=0), len(seen)) if seen else None


def _move(sim, kin, q, speed=0.3):
    from vs_grasping.robot.trajectory import JointTrajectory
    traj = JointTrajectory.linear(sim.arm_positions(), q, kin.max_velocity * speed)
    sim.follow_trajectory(traj)
    sim.run(traj.duration + 0.05)


def lay_down_towards_robot(sim, kin, object_id, q, grasp, table, shift=0.06):
    """The object on its side, its top towards the robot, its centre `shift` m (horizontal)
    towards the robot from where it stood, below the hand (raised 5 cm first and left there),
    the fingers closed again. Returns the arm's joints."""
    c, body = sim.client, sim.bodies[object_id]
    p0 = sim.body_pose(object_id)[:3, 3]
    sim.set_fingers([0.0] * 3)
    sim.run(1.0)
    up = grasp.copy()
    up[2, 3] += 0.05
    q = kin.ik(up, seed=q).q
    _move(sim, kin, q)
    away = np.r_[p0[:2] / np.linalg.norm(p0[:2]), 0.0]
    pos = p0 - shift * away
    turn = c.getQuaternionFromEuler([0.0, 0.0, math.atan2(away[1], away[0])])
    lying = c.multiplyTransforms([0, 0, 0], turn, [0, 0, 0],
                                 c.getQuaternionFromEuler([0.0, math.pi / 2, 0.0]))[1]
    radius = max(p.size[0] for p in OBJECTS[object_id].parts if p.shape == "cylinder")
    c.resetBasePositionAndOrientation(body, [pos[0], pos[1], table + radius + 0.0005], lying)
    sim.run(0.5)
    sim.set_fingers([100.0] * 3)
    sim.run(1.5)
    return q


def run(object_id="tall_mug", object_class="cup", yaws=(2.96, 2.08), cases=("held", "tipped"),
        rim=False, grid=(0.0, 0.10)):
    from vs_grasping.bench.grasp_hold_bench import plan_on_synthetic_map
    from vs_grasping.perception import localizer as loc
    from vs_grasping.perception.object_stream import LocalizerParams, ObjectStream
    from vs_grasping.planning.pregrasp import HorizontalPlane, PregraspConfig, PregraspSelector
    from vs_grasping.robot.camera import CameraIntrinsics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator
    import yaml
    from vs_grasping import PACKAGE_ROOT
    from vs_grasping.params import fill_dataclass
    shipped = yaml.safe_load(open(PACKAGE_ROOT + "/config/grasp.yaml"))
    cfg = fill_dataclass(GraspConfig, {k: v for k, v in shipped.items()
                                       if k in GraspConfig.__dataclass_fields__}).validate()
    urdf = load_robot_urdf()
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    ready = load_named_poses()["ready"]
    selector = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(ik_time_budget=1.0),
                                seeds=[ready])
    kin, table = selector.kin, sim.config.table.height
    params = LocalizerParams()
    k = sim.config.camera
    geometry = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)
    t0, out = time.time(), []
    try:
        for yaw in yaws:
            choice, _, centre = plan_on_synthetic_map(sim, selector, HorizontalPlane(table),
                                                      table, object_id, grid, yaw)
            if not choice.success:
                out.append({"yaw": yaw, "no_pregrasp": choice.message})
                continue
            for case in cases:
                stream = ObjectStream(params)
                sim.reset(arm_positions=ready, remove_objects=True)
                sim.run(0.2)
                sim.spawn_object(object_id, *grid, yaw=yaw)
                sim.run(0.3)
                sim.set_head_pan(selector.head.pan_towards(np.r_[centre, table], -0.15))
                sim.run(1.0)
                robot = SimLiftRobot(sim, kin, stream, geometry, params.hand_spheres)
                ctx = ExecutionContext("LIFT_AND_LOWER", lambda: sim.time, sim.run)
                robot.start_localizer(object_class)
                g = robot.observe_target(ctx, cfg.observe_frames, cfg.observe_timeout)
                q = choice.q_pregrasp
                _move(sim, kin, q)
                for s in np.linspace(0.0, 1.0, 6)[1:]:
                    pose = choice.pregrasp_pose.copy()
                    pose[:3, 3] = (1 - s) * choice.pregrasp_pose[:3, 3] + \
                        s * choice.grasp_pose[:3, 3]
                    q = kin.ik(pose, seed=q).q
                    _move(sim, kin, q)
                sim.set_fingers([100.0] * 3)
                sim.run(1.5)
                if case.startswith("tipped"):
                    q = lay_down_towards_robot(sim, kin, object_id, q, choice.grasp_pose, table,
                                               0.0 if case == "tipped_here" else 0.06)
                robot.q = np.asarray(q, float)
                robot.finger_reading = RIM_CLOSURE if rim and case.startswith("tipped") else None
                ud = new_userdata(object_class)
                ud["target"] = None if g is None else g.point
                z0 = sim.body_pose(object_id)[2, 3]
                top = {}
                real_move = robot.move_hand_relative

                def move(offset, ctx, real_move=real_move, top=top):
                    r = real_move(offset, ctx)
                    if offset[2] > 0.0:       # scoring: the object's height once the hand is up
                        top["z"] = sim.body_pose(object_id)[2, 3]
                    return r
                robot.move_hand_relative = move
                t_state = sim.time
                outcome = LiftAndLower(robot, cfg).execute(ud, ctx)
                rise = float(top.get("z", z0) - z0)
                lifted = rise >= 0.5 * cfg.lift_height
                out.append({"yaw": yaw, "case": case, "outcome": outcome,
                            "why": (ud["recoveries"] or [""])[-1] or ud["message"],
                            "true_rise_m": round(rise, 4), "truth_lifted": lifted,
                            "correct": (outcome == "verified") == lifted,
                            "state_sim_s": round(sim.time - t_state, 2),
                            "last_localization": robot.last_localization})
    finally:
        sim.close()
    return {"settings": {"object": object_id, "yaws": list(yaws), "cases": list(cases),
                         "rim_reading": rim, "lift_height_m": cfg.lift_height,
                         "lift_rise_fraction": cfg.lift_rise_fraction,
                         "lift_check_radius_m": cfg.lift_check_radius, "grid": list(grid)},
            "trials": out, "correct": sum(bool(t.get("correct")) for t in out),
            "seconds": round(time.time() - t0, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="tall_mug")
    ap.add_argument("--object-class", default="cup")
    ap.add_argument("--yaws", default="2.96,2.08", help="rad, comma-separated")
    ap.add_argument("--cases", default="held,tipped")
    ap.add_argument("--rim", action="store_true",
                    help="tipped: the re-squeeze reads a hand resting on the rim (60/55/55)")
    ap.add_argument("-v", "--verbose", action="store_true", help="the state's log on stderr")
    a = ap.parse_args(argv)
    if a.verbose:
        import logging
        logging.basicConfig(level=logging.INFO, format="%(message)s")
    print(json.dumps(run(a.object, a.object_class, [float(y) for y in a.yaws.split(",")],
                         [c for c in a.cases.split(",") if c], a.rim), indent=1))


if __name__ == "__main__":
    main()
