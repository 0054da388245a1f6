"""Object centre bench (ROS-free): how far the stack's estimate of an object's centre lies from the
truth, and which part of the perception puts it there.

For each object (the five benchmark objects and the three evaluation-only ones) at each table
grid position and yaw: the simulator renders the head camera (the mapping sweep's pans, then the
head aimed as TURN_HEAD_TO_OBJECT aims it), the ROS-free cores measure as the nodes do:
  - the map: mapping.octomap_core.OctomapCore integrates the sweep's depth images (voxel
    centres), and its support surface;
  - g: perception.localizer.measure on the aimed image (the box: the object's segmentation box,
    the "perfect" detection; `--detector` runs the ONNX detector instead), median of `frames`
    renders (the executive's observe_frames);
  - the shape: planning.object_shape.measure_object_shape(map voxels, g, surface, sight, the
    class's prior half depth, resolution) with config/planning.yaml's object_shape keys;
  - the centre the grasp goes to: as PregraspSelector.object_centre does it, g moved by the
    measured radius along the horizontal line of sight from the head's pan axis.
Truth (scoring only): the simulator's object pose (its body axis), the body radius (width / 2).

Each placement is measured with three localizer settings on the same images and map: "config"
(config/object_localizer.yaml as it is), "z_percentile" (near_side off: the reference
statistic, the 25th percentile of z) and "near_side" (on).

Per object and setting (mm, medians over the placements, signed along the line of sight: + =
beyond the truth, i.e. too far from the robot): g_error (g vs the true near-side point on the
line of sight), radius_error (measured radius - true), centre_error (the grasp's centre),
centre_lateral (across the line of sight, + = to the left), centre_distance (|centre - axis|;
its worst: centre_distance_max), shape_centre_error / _distance (the shape's own fitted axis,
which the pregrasp does not use).

Usage: rosrun vs_grasping bench_object_centre [--objects a,b] [--yaws 0,2.1] [--noise]
       [--detector] [--frames 5] [--out file.json] [--dump DIR]
       (also python3 -m vs_grasping.bench.centre_bench; --dump writes each placement's map, g
       and truth: test/data/centre_bench_maps.npz is cropped from them)
"""
import argparse
import json
import os
import sys

import numpy as np
import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.sim.objects import OBJECTS

ALL_OBJECTS = ("water_bottle", "tall_mug", "coffee_cup", "espresso_cup", "orange",
               "small_bottle", "short_mug", "paper_cup")
GRID = ((-0.125, 0.0), (0.0, 0.10), (0.125, 0.20))     # m, table grid frame (x left, y away)


def _yaml(name):
    with open(os.path.join(PACKAGE_ROOT, "config", name)) as f:
        return yaml.safe_load(f)


def _shape_config():
    from vs_grasping.planning.object_shape import ObjectShapeConfig
    keys = _yaml("planning.yaml")["pregrasp"].get("object_shape", {}) or {}
    return ObjectShapeConfig(**keys).validate()


def _localizer_config():
    from vs_grasping.perception.object_stream import LocalizerParams
    from vs_grasping.params import fill_dataclass
    return fill_dataclass(LocalizerParams, _yaml("object_localizer.yaml")).localizer_config()


def _half_depth(class_name):
    table = _yaml("planning.yaml")["pregrasp"]["half_depth"]
    return float(table.get(class_name, table["default"]))


class CentreBench:
    """The simulator, the head model and the cores, reused over placements."""

    def __init__(self, noise=False, detector=False, frames=5, seed=1, dump_dir=None):
        self.dump_dir = dump_dir
        from vs_grasping.perception.localizer import CameraGeometry
        from vs_grasping.planning.pregrasp import HeadModel
        from vs_grasping.robot.model import load_robot_urdf
        from vs_grasping.sim.simulator import SimConfig, Simulator
        self.urdf = load_robot_urdf()
        self.sim = Simulator(SimConfig(depth_noise=noise, seed=seed), urdf_xml=self.urdf)
        self.head = HeadModel(self.urdf)
        k = self.sim.config.camera
        self.k = k
        self.geometry = CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)
        from dataclasses import replace
        base = _localizer_config()
        # "config": as configured; the others: the z percentile (the reference) and the
        # near-side percentile, whatever the configuration says
        self.variants = {"config": base, "z_percentile": replace(base, near_side=False),
                         "near_side": replace(base, near_side=True)}
        self.shape_config = _shape_config()
        self.sweep_pans = tuple(_yaml("grasp.yaml")["sweep_pans"])
        self.pan_offset = float(_yaml("grasp.yaml")["head_pan_offset"])
        self.frames = int(frames)
        self.detector = None
        if detector:
            from vs_grasping.perception.detector import Detector
            from vs_grasping.perception.object_stream import LocalizerParams
            p = LocalizerParams()
            self.detector = Detector(p.model_path(), None, 1, p.score_threshold, p.nms_iou)

    def close(self):
        self.sim.close()

    def _look(self, pan, seconds=1.2):
        self.sim.set_head_pan(pan)
        self.sim.run(seconds)

    def _base_T_camera(self):
        return np.linalg.inv(self.sim.world_T_base()) @ self.sim.camera_pose()

    def _boxes(self, object_id, rgb, seg):
        from vs_grasping.perception.detector import Detection
        cls = OBJECTS[object_id].class_name
        if self.detector is not None:
            return [d for d in self.detector.detect(rgb, classes=[cls])]
        body = self.sim.bodies[object_id]
        v, u = np.nonzero(seg == body)
        if not len(u):
            return []
        return [Detection(-1, cls, 1.0, np.array([u.min(), v.min(), u.max() + 1.0, v.max() + 1.0]))]

    def measure(self, object_id, gx, gy, yaw):
        """One placement's record (dict of m values), or None when the object was not seen."""
        spec = OBJECTS[object_id]
        core, points, truth = self.perceive(object_id, gx, gy, yaw)
        if not all(points.values()):
            return None
        out = {}
        for name, pts in points.items():
            out[name] = self._centre(core, np.median(pts, axis=0), spec, truth)
        if self.dump_dir:
            surface = core.support_surface(below=truth)
            np.savez(os.path.join(self.dump_dir, "%s_%+.3f_%.2f_%.1f.npz" % (
                object_id, gx, gy, yaw)), occupied=np.asarray(core.occupied_centres(), float),
                resolution=core.config.resolution, truth=truth, true_radius=spec.width / 2,
                prior=_half_depth(spec.class_name), pan_axis_xy=self.head.pan_axis_xy,
                normal=surface.surface.normal if surface.ok else np.r_[0.0, 0.0, 1.0],
                offset=surface.surface.offset if surface.ok else self.sim.config.table.height,
                **{"g_" + name: np.median(pts, axis=0) for name, pts in points.items()})
        return out

    def perceive(self, object_id, gx, gy, yaw):
        """(OctomapCore of the sweep's map, {variant: [g (3,) m base_link per frame]}, the true
        centre (3,) m base_link) of the object spawned alone at grid (gx, gy) with yaw rad."""
        from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore
        from vs_grasping.perception import localizer as loc
        spec = OBJECTS[object_id]
        sim = self.sim
        sim.reset(remove_objects=True)
        sim.run(0.1)
        sim.spawn_object(object_id, gx, gy, yaw=yaw)
        sim.run(0.4)
        base_inv = np.linalg.inv(sim.world_T_base())
        truth = (base_inv @ sim.body_pose(object_id))[:3, 3]
        # the sweep's map
        core = OctomapCore(OctomapConfig())
        for pan in self.sweep_pans:
            self._look(pan)
            _, depth, _ = sim.render()
            core.integrate_depth(depth, self.k.matrix(), self._base_T_camera())
        # g at the aimed pan (the executive: head_pan_towards(g) + offset; aimed at the truth
        # here, a centimetre does not change the view)
        self._look(self.head.pan_towards(truth, self.pan_offset))
        base_T_cam = self._base_T_camera()
        points = {name: [] for name in self.variants}
        for _ in range(self.frames):
            sim.run(0.05)
            rgb, depth, seg = sim.render(segmentation=True)
            dets = self._boxes(object_id, rgb, seg)
            for name, cfg in self.variants.items():
                res, _ = loc.measure(dets, depth, self.geometry, spec.class_name, cfg,
                                     base_from_camera=base_T_cam)
                if res.point is not None:
                    points[name].append(base_T_cam[:3, :3] @ res.point + base_T_cam[:3, 3])
        return core, points, truth

    def _centre(self, core, g, spec, truth):
        from vs_grasping.planning.object_shape import measure_object_shape
        from vs_grasping.planning.pregrasp import centre_height_from_map
        sim = self.sim
        surface = core.support_surface(below=g)
        surface = surface.surface if surface.ok else None
        if surface is None:
            from vs_grasping.planning.pregrasp import HorizontalPlane
            surface = HorizontalPlane(sim.config.table.height)
        occ = np.asarray(core.occupied_centres(), float).reshape(-1, 3)
        res_m = core.config.resolution
        prior = _half_depth(spec.class_name)
        sight = g[:2] - self.head.pan_axis_xy
        sight /= np.linalg.norm(sight)
        # as the pregrasp pipeline: the map's centre height, then the shape
        centre0 = g + prior * np.r_[sight, 0.0]
        height = centre_height_from_map(occ, centre0, prior + 0.02, surface, res_m)
        if height is not None and abs(height - g[2]) > 0.005:
            g = np.r_[g[:2], height]
        shape = measure_object_shape(occ, g, surface, sight, prior, res_m, self.shape_config)
        radius = shape.radius if shape.measured else prior
        centre = g[:2] + radius * sight          # PregraspSelector.object_centre
        true_r = spec.width / 2
        # the true near side: along the sight line through g's horizontal position
        t_sight = truth[:2] - self.head.pan_axis_xy
        t_sight /= np.linalg.norm(t_sight)
        across = np.array([-sight[1], sight[0]])
        return {
            "g_error": float((g[:2] - (truth[:2] - true_r * t_sight)) @ sight),
            "radius_error": float(radius - true_r),
            "centre_error": float((centre - truth[:2]) @ sight),
            "centre_lateral": float((centre - truth[:2]) @ across),
            "centre_distance": float(np.linalg.norm(centre - truth[:2])),
            "shape_centre_error": float((shape.centre[:2] - truth[:2]) @ sight),
            "shape_centre_distance": float(np.linalg.norm(shape.centre[:2] - truth[:2])),
            "shape_measured": bool(shape.measured),
            "shape_message": shape.message,
        }


def _median_mm(records, key):
    vals = [r[key] for r in records if r is not None]
    return round(1000.0 * float(np.median(vals)), 1) if vals else None


def _max_mm(records, key):
    vals = [abs(r[key]) for r in records if r is not None]
    return round(1000.0 * float(np.max(vals)), 1) if vals else None


KEYS = ("g_error", "radius_error", "centre_error", "centre_lateral", "centre_distance",
        "shape_centre_error", "shape_centre_distance")


def summarise(records):
    """Per object: medians (mm) of KEYS, the worst |centre_distance| (mm), placements seen."""
    seen = [r for r in records if r is not None]
    out = {k + "_mm": _median_mm(seen, k) for k in KEYS}
    out["centre_distance_max_mm"] = _max_mm(seen, "centre_distance")
    out["placements"], out["seen"] = len(records), len(seen)
    return out


def run(objects=ALL_OBJECTS, yaws=(0.0, 2.1), grid=GRID, noise=False, detector=False,
        frames=5, log=None, dump_dir=None):
    """{"settings", "objects": {object: {variant: summary, "records": [...]}}}: each placement
    measured once per localizer variant ("config", "z_percentile", "near_side") on the same
    images and map."""
    bench = CentreBench(noise=noise, detector=detector, frames=frames, dump_dir=dump_dir)
    per = {}
    try:
        for oid in objects:
            recs = []
            for gx, gy in grid:
                for yaw in yaws:
                    r = bench.measure(oid, gx, gy, yaw)
                    recs.append(r)
                    if log:
                        log("%s (%.3f, %.2f) yaw %.1f: %s" % (oid, gx, gy, yaw, "not seen" if r
                            is None else "; ".join("%s: %s" % (v, ", ".join(
                                "%s %+.1f" % (k, 1000 * rv[k]) for k in KEYS[:4]))
                                for v, rv in r.items())))
            per[oid] = {v: summarise([None if r is None else r[v] for r in recs])
                        for v in bench.variants}
            per[oid]["records"] = recs
    finally:
        bench.close()
    return {"settings": {"noise": noise, "detector": detector, "frames": frames,
                         "yaws": list(yaws), "grid": [list(p) for p in grid]},
            "objects": per}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default=",".join(ALL_OBJECTS))
    ap.add_argument("--yaws", default="0,2.1", help="rad, comma-separated")
    ap.add_argument("--noise", action="store_true", help="the simulator's depth noise on")
    ap.add_argument("--detector", action="store_true", help="ONNX detector boxes, not the "
                    "segmentation box")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--dump", help="a folder: each placement's map, g and truth as .npz (to "
                    "develop a fit offline)")
    args = ap.parse_args(argv)
    res = run([o for o in args.objects.split(",") if o],
              tuple(float(v) for v in args.yaws.split(",")), noise=args.noise,
              detector=args.detector, frames=args.frames, dump_dir=args.dump,
              log=lambda m: print(m, file=sys.stderr, flush=True))
    text = json.dumps(res, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    print(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "records"}
                      for k, v in res["objects"].items()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
