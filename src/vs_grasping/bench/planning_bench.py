"""Planning benchmark: prints one JSON object (flat keys, units in the names).

Scenes: "table" = the simulator's table (the erl_grasping scene without objects), "box" = the same
plus a box obstacle (8 x 10 x 18 cm) between the resting arm and the grid; each mapped by a head
sweep (4 pans) into an OctoMap. Targets: the 45 benchmark placements (5 objects x 3x3 grid; object
points from the geometry, as the perception would measure them; 13 cm around the object excluded).
The pregrasp is chosen on the table map and planned from the resting pose in both scenes (in
"box" only where the pregrasp configuration itself is free of the box).
Keys:
  ik_success_rate, ik_time_ms_median, ik_time_ms_p95: ArmKinematics.ik on `ik_targets` reachable
      hand poses over the table (from random collision-free configurations), seed = ready pose
  pregrasp_found, pregrasp_reference_rule, pregrasp_time_ms_median: the pregrasp choice on the 45
  rrt_connect_ms_median_<scene>, rrt_connect_ms_p95_<scene>: OMPL RRT-Connect solve time,
      resting -> pregrasp, over the plans that needed RRT-Connect
  plan_total_ms_median_<scene>, plan_total_ms_p95_<scene>: plan() total (checks, RRT-Connect,
      simplification, final fine edge check, timing, trajectory check)
  path_length_rad_median_<scene>: joint-space length of the executed path (sum over edges of
      the Euclidean joint distance); trajectory_s_median_<scene>: its timed duration
  plans_tried_<scene>, plans_succeeded_<scene>, plans_direct_<scene> (straight line was free)
  collision_checks_per_s_single, collision_checks_per_s_batch: configurations per second
  octomap_insert_points_per_s: valid depth pixels of one 640x480 frame per second of
      integrate_depth (back-projection, self filter, ray-cast insertion); octomap_insert_ms
  octomap_occupied_voxels_<scene>, octomap_resolution_m
Usage: rosrun vs_grasping bench_planning [--quick]
"""
import argparse
import json
import sys
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="9 placements instead of 45")
    ap.add_argument("--ik-targets", type=int, default=200)
    args = ap.parse_args(argv if argv is not None else sys.argv[1:])

    import pybullet
    from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore
    from vs_grasping.planning.collision import ArmCollisionChecker
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.planning.motion_planner import JointSpacePlanner, PlannerConfig
    from vs_grasping.planning.pregrasp import PregraspConfig, PregraspSelector
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.sim.objects import OBJECTS
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator

    out = {}
    urdf = load_robot_urdf()
    poses = load_named_poses()
    kin = ArmKinematics(urdf, tip="hand_tool")
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    maps = {}
    try:
        c = sim.client
        insert = []
        for scene in ("table", "box"):
            if scene == "box":
                half, centre = (0.04, 0.05, 0.09), (0.44, -0.27, 0.83)
                c.createMultiBody(0, c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half),
                                  -1, centre)
            core = OctomapCore(OctomapConfig(), urdf_xml=urdf)
            for pan in (-0.6, -0.3, 0.0, 0.3):
                sim.set_head_pan(pan)
                sim.run(0.8)
                _, depth, _ = sim.render()
                links = {n: sim.link_pose(n) for n in core.shapes if n in sim.link_index}
                links["base_link"] = np.eye(4)
                st = core.integrate_depth(depth, sim.config.camera.matrix(), sim.camera_pose(),
                                          links)
                insert.append((st.pixels_valid, st.seconds))
            maps[scene] = core.occupied_centres()
        pts, secs = np.array(insert).sum(axis=0)
        out["octomap_insert_points_per_s"] = round(pts / secs)
        out["octomap_insert_ms"] = round(1e3 * secs / len(insert), 1)
        out["octomap_occupied_voxels_table"] = len(maps["table"])
        out["octomap_occupied_voxels_box"] = len(maps["box"])
        out["octomap_resolution_m"] = core.config.resolution
        camera_xy = sim.camera_pose()[:2, 3]
    finally:
        sim.close()
    occ_all = maps["table"]

    checker = ArmCollisionChecker(urdf)
    checker.set_obstacles(occ_all, core.config.resolution)

    # IK on reachable pregrasp-like targets
    rng = np.random.default_rng(0)
    targets = []
    while len(targets) < args.ik_targets:
        q = kin.random_q(rng, margin=0.1)
        p = kin.fk(q)
        if 0.40 < p[0, 3] < 0.75 and -0.35 < p[1, 3] < 0.1 and 0.76 < p[2, 3] < 0.95 \
                and checker.is_valid(q):
            targets.append(p)
    ok, times = 0, []
    for i, p in enumerate(targets):
        t0 = time.perf_counter()
        ok += kin.ik(p, seed=poses["ready"], rng=i).success
        times.append(time.perf_counter() - t0)
    out["ik_success_rate"] = ok / len(targets)
    out["ik_time_ms_median"] = round(1e3 * float(np.median(times)), 3)
    out["ik_time_ms_p95"] = round(1e3 * float(np.percentile(times, 95)), 3)

    # collision check rates
    qs = np.array([kin.random_q(rng) for _ in range(2000)])
    t0 = time.perf_counter()
    for q in qs[:500]:
        checker.is_valid(q)
    out["collision_checks_per_s_single"] = round(500 / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    for k in range(0, 2000, 50):
        checker.valid_batch(qs[k:k + 50])
    out["collision_checks_per_s_batch"] = round(2000 / (time.perf_counter() - t0))

    # pregrasp + planning on the 45 placements
    go = SimConfig().grid_origin
    grid = [(x, y) for x in (-0.125, 0.0, 0.125) for y in (0.0, 0.10, 0.20)]
    objects = list(OBJECTS) if not args.quick else ["water_bottle"]
    planner = JointSpacePlanner(kin, checker, PlannerConfig(timeout=2.0))
    found = reference = 0
    t_choice = []
    stats = {s: {"ok": 0, "direct": 0, "tried": 0, "rrt": [], "total": [], "length": [],
                 "duration": []} for s in maps}
    q_rest = np.array(poses["resting"])
    for oid in objects:
        spec = OBJECTS[oid]
        for gx, gy in grid:
            centre = np.array([go[0] + gy, go[1] + gx])
            d = (centre - camera_xy) / np.linalg.norm(centre - camera_xy)
            g = np.array([*(centre - d * spec.width / 2), 0.74 + spec.height / 2])
            exclude = np.r_[centre, g[2]]
            occ = maps["table"][np.linalg.norm(maps["table"] - exclude, axis=1) >= 0.13]
            checker.set_obstacles(occ, core.config.resolution)
            selector = PregraspSelector(urdf, SimConfig().camera, PregraspConfig(), checker,
                                        seeds=[poses["ready"]])
            t0 = time.perf_counter()
            choice = selector.select(g, half_depth=spec.width / 2)
            t_choice.append(time.perf_counter() - t0)
            if not choice.success:
                continue
            found += 1
            reference += choice.rule.startswith("reference")
            for scene, occ_map in maps.items():
                occ = occ_map[np.linalg.norm(occ_map - exclude, axis=1) >= 0.13]
                checker.set_obstacles(occ, core.config.resolution)
                if not checker.is_valid(choice.q_pregrasp):
                    continue       # the box blocks this pregrasp itself
                st = stats[scene]
                st["tried"] += 1
                res = planner.plan(q_rest, choice.q_pregrasp)
                if res.success:
                    st["ok"] += 1
                    st["direct"] += res.planning_time == 0.0
                    st["rrt"].append(res.planning_time)
                    st["total"].append(res.total_time)
                    st["length"].append(float(np.sum(np.linalg.norm(np.diff(res.path, axis=0),
                                                                    axis=1))))
                    st["duration"].append(res.trajectory.duration)
    n = len(objects) * len(grid)
    out["placements"] = n
    out["pregrasp_found"] = found
    out["pregrasp_reference_rule"] = reference
    out["pregrasp_time_ms_median"] = round(1e3 * float(np.median(t_choice)), 1)
    for scene, st in stats.items():
        out["plans_tried_%s" % scene] = st["tried"]
        out["plans_succeeded_%s" % scene] = st["ok"]
        out["plans_direct_%s" % scene] = st["direct"]
        rrt = [t for t in st["rrt"] if t > 0] or [0.0]
        out["rrt_connect_ms_median_%s" % scene] = round(1e3 * float(np.median(rrt)), 1)
        out["rrt_connect_ms_p95_%s" % scene] = round(1e3 * float(np.percentile(rrt, 95)), 1)
        if st["total"]:
            out["plan_total_ms_median_%s" % scene] = round(1e3 * float(np.median(st["total"])), 1)
            out["plan_total_ms_p95_%s" % scene] = round(
                1e3 * float(np.percentile(st["total"], 95)), 1)
            out["path_length_rad_median_%s" % scene] = round(float(np.median(st["length"])), 3)
            out["trajectory_s_median_%s" % scene] = round(float(np.median(st["duration"])), 2)
    print(json.dumps(out))
    sys.stdout.flush()
