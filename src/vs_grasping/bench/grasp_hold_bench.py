"""Grasp-hold benchmark (ROS-free, simulator contact physics): does the pregrasp choice hold the
object when the hand ends 5-10 mm off the planned grasp?

For each object (the five benchmark objects and the three evaluation-only ones), each yaw and
each hand offset (none, and `offset` m along +-x, +-y, +-z of base_link): the object's mapped
voxels are synthesised from its collision shapes at that yaw (surface samples quantised to the
map's voxels, as the sweep maps them: OctoMap's grid, voxel faces at multiples of the
resolution in base_link unless --map-offset moves the grid), its shape measured from them (planning.object_shape),
the pregrasp chosen for the true object point on the true (flat) support plane, the arm placed
at the pregrasp, moved straight to the grasp + offset, the fingers closed, the hand lifted
`lift` m. Held: the object rose at least lift - 2 cm and the fingers did not close on nothing.
With --perceived the choice is made as the stack makes it instead: on the simulated sweep's
OctoMap and the localizer's g from the rendered images (plan_on_perceived_map; slower).

Output: one JSON object on stdout: settings, per object {trials, held, rate, by_offset:
{"none" / "+x" / ... / "-z": [held, trials]}, failures: [...]}, and the overall rate.
Usage: rosrun vs_grasping bench_grasp_hold [--objects a,b] [--yaws ...] [--offset 0.007]
[--directions 6] [--grid x,y] [--table-height 0.74] [--map-offset x,y,z] [--out file.json]
"""
import argparse
import json
import math
import sys
import time

import numpy as np

from vs_grasping.sim.objects import OBJECTS, visible_surface_point

DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
# the map's voxel grid origin in base_link (m): OctoMap's keys put voxel faces at multiples of
# the resolution in the map frame (planning.yaml frame_id: base_link), so 0 is what the stack maps
MAP_OFFSET = (0.0, 0.0, 0.0)
ALL_OBJECTS = ("water_bottle", "tall_mug", "coffee_cup", "espresso_cup", "orange",
               "small_bottle", "short_mug", "paper_cup")


def surface_samples(object_id, step=0.003):
    """(N, 3) points on the collision parts' surfaces of the object, in its bottom-centre frame."""
    out = []
    for part in OBJECTS[object_id].parts:
        if not part.collides:
            continue
        p = np.asarray(part.position, float)
        if part.shape == "cylinder":
            r, h = part.size
            n_a = max(int(2 * math.pi * r / step), 12)
            a = np.linspace(0, 2 * math.pi, n_a, endpoint=False)
            zs = np.linspace(-h / 2, h / 2, max(int(h / step), 2))
            aa, zz = np.meshgrid(a, zs)
            out.append(np.c_[r * np.cos(aa.ravel()), r * np.sin(aa.ravel()), zz.ravel()] + p)
            for rr in np.arange(0.0, r, step):           # the top cap (the bottom is unseen)
                n = max(int(2 * math.pi * rr / step), 1)
                b = np.linspace(0, 2 * math.pi, n, endpoint=False)
                out.append(np.c_[rr * np.cos(b), rr * np.sin(b), np.full(n, h / 2)] + p)
        elif part.shape == "box":
            half = np.asarray(part.size, float) / 2
            axes = [np.linspace(-hh, hh, max(int(2 * hh / step), 2)) for hh in half]
            g = np.array(np.meshgrid(*axes)).reshape(3, -1).T
            on_face = np.any(np.isclose(np.abs(g), half), axis=1)
            out.append(g[on_face] + p)
        elif part.shape == "sphere":
            r = part.size[0]
            n = max(int(4 * math.pi * r * r / step ** 2), 50)
            k = np.arange(n) + 0.5
            phi, th = np.arccos(1 - 2 * k / n), math.pi * (1 + 5 ** 0.5) * k
            out.append(np.c_[r * np.cos(th) * np.sin(phi), r * np.sin(th) * np.sin(phi),
                             r * np.cos(phi)] + p)
    return np.concatenate(out)


def object_voxels(object_id, centre_xy, yaw, table_height, resolution=0.015, offset=None):
    """Occupied voxel centres (M, 3) m of the object standing at centre_xy (base_link) with yaw
    rad on a table at table_height m, as a map of `resolution` m voxels holds them (grid origin
    `offset`, default 0: voxel faces at multiples of the resolution)."""
    pts = surface_samples(object_id)
    c, s = math.cos(yaw), math.sin(yaw)
    pts = pts @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    pts += np.r_[np.asarray(centre_xy, float)[:2], table_height]
    o = np.zeros(3) if offset is None else np.asarray(offset, float)
    keys = np.unique(np.floor((pts - o) / resolution).astype(int), axis=0)
    return (keys + 0.5) * resolution + o


def handle_box_points(object_id, centre_xy, yaw, table_height, step=0.002):
    """Surface points (K, 3) of the object's handle (its box part) in base_link, or (0, 3)."""
    spec = OBJECTS[object_id]
    boxes = [p for p in spec.parts if p.shape == "box" and p.collides]
    if not boxes:
        return np.zeros((0, 3))
    part = boxes[0]
    half = np.asarray(part.size, float) / 2
    axes = [np.linspace(-hh, hh, max(int(2 * hh / step), 2)) for hh in half]
    g = np.array(np.meshgrid(*axes)).reshape(3, -1).T + np.asarray(part.position)
    c, s = math.cos(yaw), math.sin(yaw)
    g = g @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    return g + np.r_[np.asarray(centre_xy, float)[:2], table_height]


def plan_on_synthetic_map(sim, selector, plane, table_height, object_id, grid, yaw,
                          resolution=0.015, map_offset=MAP_OFFSET):
    """(pregrasp choice, measured ObjectShape, true centre xy) for the object at grid (gx, gy)
    and `yaw`: its voxels synthesised as a sweep maps them, its shape measured from them, the
    pregrasp chosen for the true object point as the pipeline chooses it (the map's centre
    height, g's height as the top's lower bound)."""
    from vs_grasping.planning.object_shape import measure_object_shape
    from vs_grasping.planning.pregrasp import centre_height_from_map
    spec = OBJECTS[object_id]
    centre = sim.grid_to_base(*grid)[:2]
    g = visible_surface_point(object_id, centre, selector.head.pan_axis_xy, table_height)
    vox = object_voxels(object_id, centre, yaw, table_height, resolution, offset=map_offset)
    shape = measure_object_shape(vox, g, plane, centre - selector.head.pan_axis_xy,
                                 spec.width / 2, resolution)
    measured_z = float(g[2])
    height = centre_height_from_map(vox, centre, spec.width / 2 + 0.02, plane, resolution)
    if height is not None:
        g = np.r_[g[:2], height]
    choice = selector.select(g, half_depth=spec.width / 2, surface=plane, shape=shape,
                             min_top=measured_z)
    return choice, shape, centre


def plan_on_perceived_map(bench, selector, object_id, grid, yaw):
    """(pregrasp choice or None when the object was not seen, measured ObjectShape, true centre
    xy) as the stack plans it: the map of the simulated sweep and g from the localizer on the
    aimed renders (centre_bench.CentreBench.perceive: the segmentation box as the detection,
    config/object_localizer.yaml), the support surface fitted to the map; then as
    PregraspPipeline.run: the class's half depth, g's own height as the top's lower bound, the
    map's centre height where it differs from g's by more than 5 mm, the shape with
    planning.yaml's object_shape."""
    from vs_grasping.bench.centre_bench import _half_depth
    from vs_grasping.planning.object_shape import measure_object_shape
    from vs_grasping.planning.pregrasp import HorizontalPlane, centre_height_from_map
    spec = OBJECTS[object_id]
    core, points, truth = bench.perceive(object_id, *grid, yaw)
    if not points["config"]:
        return None, None, truth[:2]
    g = np.median(points["config"], axis=0)
    fit = core.support_surface(below=g)
    surface = fit.surface if fit.ok else HorizontalPlane(bench.sim.config.table.height)
    occ = np.asarray(core.occupied_centres(), float).reshape(-1, 3)
    res = core.config.resolution
    half_depth = _half_depth(spec.class_name)
    measured_z = float(g[2])
    height = centre_height_from_map(occ, selector.object_centre(g, half_depth), half_depth + 0.02,
                                    surface, res)
    if height is not None and abs(height - g[2]) > 0.005:
        g = np.r_[g[:2], height]
    sight = (selector.object_centre(g, half_depth) - g)[:2]
    shape = measure_object_shape(occ, g, surface, sight, half_depth, res, bench.shape_config)
    choice = selector.select(g, half_depth=half_depth, surface=surface, shape=shape,
                             min_top=measured_z)
    return choice, shape, truth[:2]


def _move(sim, kin, q_goal, speed=0.3):
    from vs_grasping.robot.trajectory import JointTrajectory
    traj = JointTrajectory.linear(sim.arm_positions(), q_goal, kin.max_velocity * speed)
    sim.follow_trajectory(traj)
    sim.run(traj.duration + 0.05)


def hold_trial(sim, selector, choice, object_id, gx, gy, yaw, offset, lift):
    """(held, rise m, closures): the arm at the pregrasp, straight to the grasp moved by
    `offset` (3,) m, fingers closed, lifted `lift` m straight up."""
    kin = selector.kin
    sim.reset(arm_positions=choice.q_pregrasp, remove_objects=True)
    sim.run(0.2)
    sim.spawn_object(object_id, gx, gy, yaw=yaw)
    sim.run(0.2)
    z0 = sim.body_pose(object_id)[2, 3]
    q = choice.q_pregrasp
    target = choice.grasp_pose.copy()
    target[:3, 3] += offset
    for s in np.linspace(0.0, 1.0, 6)[1:]:
        pose = choice.pregrasp_pose.copy()
        pose[:3, 3] = (1 - s) * choice.pregrasp_pose[:3, 3] + s * target[:3, 3]
        q = kin.ik(pose, seed=q).q
        _move(sim, kin, q)
    sim.set_fingers([100.0, 100.0, 100.0])
    sim.run(1.5)
    closures = sim.finger_positions().copy()
    up = target.copy()
    up[2, 3] += lift
    _move(sim, kin, kin.ik(up, seed=q).q)
    sim.run(0.5)
    rise = float(sim.body_pose(object_id)[2, 3] - z0)
    return rise >= lift - 0.02 and max(closures) < 90.0, rise, closures


def offset_name(off, offset):
    """'none', '+x', '-z', ...: the direction (base_link) of a hand offset (3,) m of size offset."""
    if not np.any(off):
        return "none"
    i = int(np.argmax(np.abs(off)))
    return ("+" if off[i] > 0 else "-") + "xyz"[i]


def _tally(by_offset, off, offset, held):
    """Count one trial in by_offset[direction] = [held, trials]."""
    cell = by_offset.setdefault(offset_name(off, offset), [0, 0])
    cell[0] += int(held)
    cell[1] += 1


def run(objects=ALL_OBJECTS, yaws=(0.0, 1.0, 2.1, 3.0), offset=0.007, directions=6,
        grid=(0.0, 0.10), lift=0.03, resolution=0.015, max_seconds=None, log=None,
        table_height=None, map_offset=MAP_OFFSET, perceived=False):
    """The benchmark's result dict (see the module docstring). directions < 6: each yaw takes
    `directions` of the six, rotating through them (a subsample). table_height: m (None: the
    simulator's default table). perceived: the map, surface and g from the simulated sweep and
    localizer (plan_on_perceived_map) instead of the synthetic map and true g."""
    from vs_grasping.planning.pregrasp import HorizontalPlane, PregraspConfig, PregraspSelector
    from vs_grasping.robot.camera import CameraIntrinsics
    from vs_grasping.robot.model import load_robot_urdf
    from vs_grasping.robot.poses import load_named_poses
    from vs_grasping.sim.simulator import SimConfig, Simulator
    urdf = load_robot_urdf()
    bench = None
    if perceived:
        from vs_grasping.bench.centre_bench import CentreBench
        bench = CentreBench()
        sim = bench.sim
    else:
        sim = Simulator(SimConfig(), urdf_xml=urdf)
    # IK restarts bounded by count, not time: the same choice however busy the machine is
    selector = PregraspSelector(urdf, CameraIntrinsics(), PregraspConfig(ik_time_budget=1.0),
                                seeds=[load_named_poses()["ready"]])
    if table_height is not None:
        sim.set_table(height=table_height)
    table = sim.config.table.height if table_height is None else float(table_height)
    plane = HorizontalPlane(table)
    t0 = time.time()
    per = {}
    stopped = False
    try:
        for oid in objects:
            rec = per.setdefault(oid, {"trials": 0, "held": 0, "no_pregrasp": 0,
                                       "by_offset": {}, "failures": []})
            for k, yaw in enumerate(yaws):
                if max_seconds and time.time() - t0 > max_seconds:
                    stopped = True
                    break
                if perceived:
                    choice, shape, centre = plan_on_perceived_map(bench, selector, oid, grid,
                                                                  yaw)
                else:
                    choice, shape, centre = plan_on_synthetic_map(
                        sim, selector, plane, table, oid, grid, yaw, resolution, map_offset)
                dirs = [DIRECTIONS[(k * directions + i) % 6] for i in range(directions)]
                offsets = [np.zeros(3)] + [offset * np.asarray(d, float) for d in dirs]
                if choice is None:
                    rec["trials"] += len(offsets)
                    rec["failures"].append("yaw %.2f: not seen" % yaw)
                    for off in offsets:
                        _tally(rec["by_offset"], off, offset, False)
                    continue
                if not choice.success:
                    rec["trials"] += len(offsets)
                    rec["no_pregrasp"] += len(offsets)
                    for off in offsets:
                        _tally(rec["by_offset"], off, offset, False)
                    rec["failures"].append("yaw %.2f: %s" % (yaw, choice.message))
                    continue
                for off in offsets:
                    held, rise, closures = hold_trial(sim, selector, choice, oid, *grid, yaw,
                                                      off, lift)
                    rec["trials"] += 1
                    rec["held"] += int(held)
                    _tally(rec["by_offset"], off, offset, held)
                    if not held:
                        rec["failures"].append(
                            "yaw %.2f offset %s mm: rose %.3f m, fingers %s (%s; %s)"
                            % (yaw, np.round(off * 1000).astype(int).tolist(), rise,
                               np.round(closures).astype(int).tolist(), choice.message[:60],
                               shape.message))
                    if log:
                        log("%s yaw %.2f offset %s: %s" % (oid, yaw, np.round(off, 3).tolist(),
                                                          "held" if held else "dropped"))
            rec["rate"] = rec["held"] / rec["trials"] if rec["trials"] else None
            if stopped:
                break
    finally:
        sim.close()
    trials = sum(r["trials"] for r in per.values())
    held = sum(r["held"] for r in per.values())
    return {"settings": {"objects": list(objects), "yaws": list(yaws), "offset_m": offset,
                         "table_height_m": table,
                         "directions": directions, "grid": list(grid), "lift_m": lift,
                         "map_resolution_m": resolution,
                         "map_offset_m": [float(v) for v in map_offset],
                         "perceived": bool(perceived)},
            "objects": per, "trials": trials, "held": held,
            "rate": held / trials if trials else None, "stopped_early": stopped,
            "seconds": round(time.time() - t0, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default=",".join(ALL_OBJECTS))
    ap.add_argument("--yaws", default="0,1.0,2.1,3.0", help="rad, comma-separated")
    ap.add_argument("--offset", type=float, default=0.007, help="m, hand offset")
    ap.add_argument("--directions", type=int, default=6, help="offset directions per yaw (1-6)")
    ap.add_argument("--lift", type=float, default=0.03, help="m")
    ap.add_argument("--table-height", type=float, default=None,
                    help="m, the table top (default: the simulator's, 0.74)")
    ap.add_argument("--map-offset", default="0,0,0",
                    help="m, x,y,z of the synthetic map's voxel grid origin in base_link "
                         "(0,0,0: OctoMap's keys, as the stack maps; others: the grid's phase)")
    ap.add_argument("--perceived", action="store_true",
                    help="plan on the simulated sweep's map and the localizer's g (as the stack "
                         "sees the object) instead of the synthetic map and the true g")
    ap.add_argument("--grid", default="0,0.10",
                    help="m, x,y of the object in the table's grid frame (x to the robot's left, "
                         "y away from it; the benchmark scenarios' positions)")
    ap.add_argument("--max-seconds", type=float, default=None, help="stop after this long")
    ap.add_argument("--out", default="", help="also write the JSON here")
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per trial on stderr")
    a = ap.parse_args(argv)
    if not 1 <= a.directions <= 6:
        ap.error("--directions must be in 1..6")
    if len(a.map_offset.split(",")) != 3:
        ap.error("--map-offset needs x,y,z")
    if len(a.grid.split(",")) != 2:
        ap.error("--grid needs x,y")
    result = run([o for o in a.objects.split(",") if o],
                 [float(y) for y in a.yaws.split(",")], a.offset, a.directions,
                 grid=tuple(float(v) for v in a.grid.split(",")), lift=a.lift,
                 max_seconds=a.max_seconds, table_height=a.table_height,
                 map_offset=[float(v) for v in a.map_offset.split(",")], perceived=a.perceived,
                 log=(lambda m: print(m, file=sys.stderr, flush=True)) if a.verbose else None)
    text = json.dumps(result, indent=1)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
