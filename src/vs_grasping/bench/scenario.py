"""Benchmark scenarios (ROS-free): the YAML schema, its validation and the expansion into trials.

A scenario is a YAML path or the name of one in config/scenarios/ (`resolve_scenario`);
`load_scenario` validates it and expands it into the ordered list of `trial.Trial`s that the
runner (`benchmark_runner`) schedules and `nodes/scene_loader` places on the simulated table.

Scenario YAML (every length in m, angle in rad, time in s)::

    name: erl_grasping            # optional; default: the file's stem
    description: "..."            # optional, free text
    seed: 1                       # int; per-trial seeds derive from it and the trial index
    repetitions: 1                # each trial is run this many times (also per group)
    success_lift: 0.02            # m, success when the object rose MORE than this (reference, RSBB)
    settle_time: 0.5              # s sim time between spawning and the grasp request
    trial_timeout: 600            # s WALL time for one grasp request before the trial is ABORTED
    # the world (scenario default; a group or a trial may override each one):
    table_height: 0.74            # m, table top, any value in [0.55, 0.90]; the simulator
                                  # rebuilds its table per trial (sim/reset)
    table_size: [1.20, 0.80]      # m, [width (base y), depth (base x)], width in [0.60, 2.00],
                                  # depth in [0.50, 1.50]; near edge and centre line stay put
    # stack configuration (scenario default; a group or a trial may override each one):
    arm_mount_error: "0 0 0 0 0 0"     # "x y z roll pitch yaw" (m, rad) or a list of 6 numbers
    camera_mount_error: "0 0 0 0 0 0"  # same, the believed camera mount (head axes)
    visual_feedback: true              # false = the open-loop baseline
    target_tracking: false
    stopping_distance: 0.005           # m
    servo_gain: ""                     # "" = the servo's default, else a number (1/s)
    calibrate: false                   # true = calibrate_arm_mount --execute once per stack
                                       # before its trials; the stack then runs corrected
    online_correction: true            # false = without the grasp pipeline's online arm
                                       # correction from the wrist tags (visual servoing)
    base_motion: true                  # false = the mobile base stays where it starts (the
                                       # launch arg base_motion:=false): no repositioning
    # placement defaults (a group or a trial may override):
    yaw: 0.0                      # rad, or "random" (uniform in [-pi, pi) from the trial seed)
    position_jitter: 0.0          # m, uniform in [-j, j] on x and y of an explicit position
    region: {x: [-0.25, 0.25], y: [0.0, 0.30]}   # m, grid frame: where `position: random` and
                                  # random distractors are drawn (default: this reachable part
                                  # of the table), cut to the trial's table less the margin
    distractors:                  # objects placed beside the target, not to be grasped: a list
      - {object: orange, position: [0.25, 0.30], yaw: 0.0}   # position/yaw may be "random"
    # or random draws:  distractors: {count: [0, 3], objects: [orange, tall_mug, ...]}
    #   count: an int or [min, max] (uniform); objects: the pool (default: every catalogue
    #   object, the target's class included); each draw: object, position in `region`, yaw
    #   uniform in [-pi, pi); a draw that breaks a rule redraws object and position together
    # then exactly one of:
    trials:                       # explicit list; position: [x, y] or "random" (in `region`)
      - {object: water_bottle, class: bottle, position: [0.0, 0.10], yaw: 0.0}
    grid:                         # generator: every object at every (x, y), object-major order
      objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
      x: [-0.125, 0.0, 0.125]     # m, table grid frame (x to the robot's left)
      y: [0.0, 0.10, 0.20]        # m, away from the robot; positions ordered y, then x
    random:                       # generator: per_object trials of each object at random
      objects: [water_bottle, small_bottle]        # positions in `region` (object-major order)
      per_object: 3
    groups:                       # several blocks, each with its own overrides and trials/grid
      - {name: open_loop, visual_feedback: false, trials: [...]}
      - {name: grid, grid: {...}}
    # a block (a group, or the scenario without groups) may also have a sweep: its trials are
    # run at each magnitude of one stack error, in each visual_feedback mode
    sweep:
      parameter: arm_mount_error  # or camera_mount_error
      direction: left             # forward, back, left, right, up, down (+-x, +-y, +-z), roll,
                                  # pitch, yaw, or 6 numbers: the step "x y z roll pitch yaw"
      magnitudes: [0.0, 0.04, 0.08, 0.12]   # m (translation) or rad (rotation), >= 0: the
                                  # block's own error + magnitude x direction
      unit: cm                    # shown in the summary and the envelope figure: cm, mm, m,
                                  # deg or rad (default cm for a translation, deg for a rotation)
      visual_feedback: [true, false]        # modes (default: the block's visual_feedback)

A sweep expands its block into one group per (mode, magnitude), named
`<block>/<servo|open_loop>/<magnitude in unit>` (e.g. `arm_left/servo/8cm`), mode-major then
magnitude order; `Scenario.sweep_points` describes each such group (`SweepPoint`), from which
the summary draws the envelope (success against the error, one line per block and mode).

The table grid frame: origin 0.14 m behind the table's near edge on its centre line (base_link
(0.50, -0.10) for the default table), at the table top's height; x to the robot's left, y away.

Placement rules (deterministic: every draw comes from `random.Random(trial seed)`, in the order
target position, target yaw, then the distractors): objects stay on the trial's table with their
half-width + 1 cm margin (the simulator's spawn rule); no two objects closer than the sum of
their footprint radii (handles included) + 2 cm (`MIN_GAP`); the target is by contract the
requested class's object nearest to the robot (base_link origin, in xy), so a distractor of the
target's class must be at least `SAME_CLASS_MARGIN` (5 cm) farther from the robot. Random draws
that break a rule are redrawn (up to `MAX_DRAWS`), explicit positions that break one are refused.

A trial's `class`, when given, must be the object's class. Unknown fields, wrong types, unknown
objects, values out of range, positions off the table and explicit overlaps are refused with a
ValueError naming the field, e.g. ``trials[3].object: unknown object 'mug' (known: ...)``.
"""
import hashlib
import math
import os
import random
import re
from dataclasses import dataclass, field
from typing import Dict, List, Tuple

import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.bench.field_checks import (check_bool, check_fields, check_number, check_pose6,
                                            check_position, check_yaw)
from vs_grasping.bench.trial import Placement, StackConfig, Trial
from vs_grasping.sim.objects import (OBJECTS, TABLE_DEPTH_RANGE, TABLE_HEIGHT_RANGE,
                                     TABLE_WIDTH_RANGE, TableSpec)
from vs_grasping.sim.objects import footprint_radius as objects_footprint_radius

SCENARIO_DIR = os.path.join(PACKAGE_ROOT, "config", "scenarios")   # the built-in scenarios

STACK_FIELDS = ("arm_mount_error", "camera_mount_error", "visual_feedback", "target_tracking",
                "stopping_distance", "servo_gain", "calibrate", "online_correction",
                "base_motion")
WORLD_FIELDS = ("table_height", "table_size")
PLACEMENT_FIELDS = ("yaw", "position_jitter", "region", "distractors")
SCENARIO_FIELDS = ("name", "description", "seed", "repetitions", "success_lift",
                   "settle_time", "trial_timeout") + WORLD_FIELDS + STACK_FIELDS + \
    PLACEMENT_FIELDS + ("trials", "grid", "random", "groups", "sweep")
GROUP_FIELDS = ("name", "repetitions") + WORLD_FIELDS + STACK_FIELDS + PLACEMENT_FIELDS + (
    "trials", "grid", "random", "sweep")
TRIAL_FIELDS = ("object", "class", "position") + WORLD_FIELDS + STACK_FIELDS + PLACEMENT_FIELDS
GRID_FIELDS = ("objects", "x", "y")
RANDOM_FIELDS = ("objects", "per_object")
DISTRACTOR_FIELDS = ("object", "class", "position", "yaw")
DISTRACTOR_DRAW_FIELDS = ("count", "objects")
SWEEP_FIELDS = ("parameter", "direction", "magnitudes", "unit", "visual_feedback")
SWEEP_PARAMETERS = ("arm_mount_error", "camera_mount_error")
SWEEP_DIRECTIONS = {           # unit steps of "x y z roll pitch yaw" (the error's own axes)
    "forward": (1, 0, 0, 0, 0, 0), "back": (-1, 0, 0, 0, 0, 0),
    "left": (0, 1, 0, 0, 0, 0), "right": (0, -1, 0, 0, 0, 0),
    "up": (0, 0, 1, 0, 0, 0), "down": (0, 0, -1, 0, 0, 0),
    "roll": (0, 0, 0, 1, 0, 0), "pitch": (0, 0, 0, 0, 1, 0), "yaw": (0, 0, 0, 0, 0, 1)}
SWEEP_UNITS = {"m": 1.0, "cm": 100.0, "mm": 1000.0, "rad": 1.0, "deg": 180.0 / math.pi}
MAX_SWEEP_MAGNITUDES = 50

REACHABLE_REGION = ((-0.25, 0.25), (0.0, 0.30))
"""m, grid frame (x range, y range): the reachable part of the table where random positions are
drawn by default (the reference grid spans x +-0.125, y 0..0.20)."""
MIN_GAP = 0.02               # m, free space between two objects' footprints
SAME_CLASS_MARGIN = 0.05     # m, a same-class distractor is at least this much farther away
MAX_DRAWS = 1000             # random redraws of one placement before the trial is refused
MAX_DISTRACTORS = 6

DEFAULTS = {
    "table_height": TableSpec().height, "table_size": (TableSpec().width, TableSpec().depth),
    "seed": 0, "repetitions": 1, "success_lift": 0.02, "settle_time": 0.5,
    "trial_timeout": 600.0, "arm_mount_error": (0.0,) * 6, "camera_mount_error": (0.0,) * 6,
    "visual_feedback": True, "target_tracking": False, "stopping_distance": 0.005,
    "servo_gain": "", "calibrate": False, "online_correction": True, "base_motion": True,
    "yaw": 0.0, "position_jitter": 0.0, "region": REACHABLE_REGION,
    "distractors": (),
}


# ---------------------------------------------------------------------------------- geometry
def grid_origin(table: TableSpec = TableSpec()) -> Tuple[float, float]:
    """base_link xy (m) of the table grid frame's origin (TableSpec.grid_origin, the same as
    the simulator's SimConfig.grid_origin)."""
    return tuple(float(v) for v in table.grid_origin)


def table_spec(height: float, size) -> TableSpec:
    """The default table with top `height` (m) and `size` [width, depth] (m), validated."""
    return TableSpec(height=float(height), width=float(size[0]), depth=float(size[1])).validate()


def table_limits(object_id: str, origin=None, table: TableSpec = TableSpec()):
    """Allowed (x_min, x_max, y_min, y_max) of `object_id`'s centre in the table grid frame, m:
    the table top less the object's half-width + 1 cm (the simulator's spawn rule)."""
    gx, gy = origin if origin is not None else grid_origin(table)
    margin = OBJECTS[object_id].width / 2 + 0.01
    # grid x = base y - gy, grid y = base x - gx
    return (table.centre_y - table.width / 2 + margin - gy,
            table.centre_y + table.width / 2 - margin - gy,
            table.near_edge_x + margin - gx,
            table.near_edge_x + table.depth - margin - gx)


def footprint_radius(object_id: str) -> float:
    """Radius (m) of the object's footprint seen from above (sim.objects.footprint_radius)."""
    return objects_footprint_radius(OBJECTS[object_id])


def robot_distance(position, origin) -> float:
    """Horizontal distance (m) from the robot (base_link origin) to a grid-frame position."""
    return math.hypot(origin[0] + position[1], origin[1] + position[0])


@dataclass(frozen=True)
class SweepPoint:
    """One group that a sweep made: the sweep (its block's name), the swept parameter, the
    direction (a name of SWEEP_DIRECTIONS or the 6 numbers as text), the magnitude (m or rad),
    the display unit and its scale (unit per m or rad), the mode, this point's stack and the
    stack the same sweep has at magnitude 0 (another sweep's point with that stack stands in
    for a missing 0)."""
    sweep: str
    parameter: str
    direction: str
    magnitude: float
    unit: str
    scale: float
    visual_feedback: bool
    stack: StackConfig
    zero_stack: StackConfig

    @property
    def mode(self) -> str:
        return mode_name(self.visual_feedback)


def mode_name(visual_feedback: bool) -> str:
    """'servo' (visual servoing) or 'open_loop' (the baseline): a sweep group name's middle."""
    return "servo" if visual_feedback else "open_loop"


@dataclass
class Scenario:
    """A validated scenario: its trials in run order and the YAML it came from. table_height:
    the scenario-level default (m; groups and trials may override it)."""
    name: str
    description: str
    table_height: float
    seed: int
    trials: List[Trial] = field(default_factory=list)
    source: dict = field(default_factory=dict)          # the YAML as loaded
    sweep_points: Dict[str, "SweepPoint"] = field(default_factory=dict)   # by group name

    @property
    def groups(self) -> List[str]:
        return list(dict.fromkeys(t.group for t in self.trials))


# ---------------------------------------------------------------------------------- validation
def _object_id(v, path):
    if not isinstance(v, str) or v not in OBJECTS:
        raise ValueError("%s: unknown object %r (known: %s)" % (path, v, ", ".join(OBJECTS)))
    return v


def _class_matches(d, object_id, path):
    if "class" in d and d["class"] != OBJECTS[object_id].class_name:
        raise ValueError("%s.class: %r does not match object %r (class %r)"
                         % (path, d["class"], object_id, OBJECTS[object_id].class_name))


def _on_table(object_id, pos, path, origin, table):
    x0, x1, y0, y1 = table_limits(object_id, origin, table)
    if not (x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1):
        raise ValueError("%s: (%.3f, %.3f) m is off the table for %s (allowed x in [%.3f, %.3f], "
                         "y in [%.3f, %.3f] m, grid frame, table %.2f x %.2f m)"
                         % (path, pos[0], pos[1], object_id, x0, x1, y0, y1, table.width,
                            table.depth))


def _position_or_random(v, path):
    if v == "random":
        return v
    return check_position(v, path)


def _stack_value(name, v, path):
    if name in ("arm_mount_error", "camera_mount_error"):
        return check_pose6(v, path)
    if name in ("visual_feedback", "target_tracking", "calibrate", "online_correction",
                "base_motion"):
        return check_bool(v, path)
    if name == "stopping_distance":
        return check_number(v, path, 0.001, 0.1)
    if name == "servo_gain":
        if v == "" or v is None:
            return ""
        return "%g" % check_number(v, path, 0.0)
    raise AssertionError(name)


def _table_size(v, path):
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ValueError("%s: expected [width, depth] in m, got %r" % (path, v))
    return (check_number(v[0], path + "[0] (width)", *TABLE_WIDTH_RANGE),
            check_number(v[1], path + "[1] (depth)", *TABLE_DEPTH_RANGE))


def _region(v, path):
    check_fields(v, ("x", "y"), path)
    out = []
    for axis in ("x", "y"):
        r = v.get(axis, REACHABLE_REGION[0 if axis == "x" else 1])
        p = "%s.%s" % (path, axis)
        if not isinstance(r, (list, tuple)) or len(r) != 2:
            raise ValueError("%s: expected [min, max] in m, got %r" % (p, r))
        lo, hi = check_number(r[0], p + "[0]", -1.0, 1.5), check_number(r[1], p + "[1]", -1.0, 1.5)
        if lo > hi:
            raise ValueError("%s: min %.3f > max %.3f m" % (p, lo, hi))
        out.append((lo, hi))
    return tuple(out)


def _distractors(v, path):
    """An explicit list -> tuple of Placement (position / yaw may be "random", resolved per
    trial); a mapping {count, objects} -> dict(count=(lo, hi), objects=tuple)."""
    if isinstance(v, dict):
        check_fields(v, DISTRACTOR_DRAW_FIELDS, path)
        if "count" not in v:
            raise ValueError("%s.count: missing (required): an int or [min, max]" % path)
        c, cp = v["count"], path + ".count"
        if isinstance(c, (list, tuple)):
            if len(c) != 2:
                raise ValueError("%s: expected an int or [min, max], got %r" % (cp, c))
            lo = check_number(c[0], cp + "[0]", 0, MAX_DISTRACTORS, integer=True)
            hi = check_number(c[1], cp + "[1]", 0, MAX_DISTRACTORS, integer=True)
            if lo > hi:
                raise ValueError("%s: min %d > max %d" % (cp, lo, hi))
        else:
            lo = hi = check_number(c, cp, 0, MAX_DISTRACTORS, integer=True)
        pool = v.get("objects", list(OBJECTS))
        if not isinstance(pool, list) or not pool:
            raise ValueError("%s.objects: expected a non-empty list of object ids" % path)
        pool = tuple(_object_id(o, "%s.objects[%d]" % (path, i)) for i, o in enumerate(pool))
        return {"count": (lo, hi), "objects": pool}
    if not isinstance(v, (list, tuple)):
        raise ValueError("%s: expected a list of {object, position, yaw} or {count, objects}, "
                         "got %r" % (path, v))
    out = []
    for i, d in enumerate(v):
        p = "%s[%d]" % (path, i)
        check_fields(d, DISTRACTOR_FIELDS, p)
        for req in ("object", "position"):
            if req not in d:
                raise ValueError("%s.%s: missing (required)" % (p, req))
        oid = _object_id(d["object"], p + ".object")
        _class_matches(d, oid, p)
        pos = _position_or_random(d["position"], p + ".position")
        yaw = check_yaw(d.get("yaw", 0.0), p + ".yaw")
        out.append(Placement(oid, pos, yaw))
    return tuple(out)


def _settings(d, names, path, inherited):
    """Validated values of the inheritable fields present in mapping `d`, over `inherited`."""
    s = dict(inherited)
    pre = path + "." if path else ""
    for name in names:
        if name not in d:
            continue
        v, p = d[name], pre + name
        if name in STACK_FIELDS:
            s[name] = _stack_value(name, v, p)
        elif name == "table_height":
            s[name] = check_number(v, p, *TABLE_HEIGHT_RANGE)
        elif name == "table_size":
            s[name] = _table_size(v, p)
        elif name == "yaw":
            s[name] = check_yaw(v, p)
        elif name == "position_jitter":
            s[name] = check_number(v, p, 0.0, 0.05)
        elif name == "region":
            s[name] = _region(v, p)
        elif name == "distractors":
            s[name] = _distractors(v, p)
        elif name == "repetitions":
            s[name] = check_number(v, p, 1, 1000, integer=True)
        elif name == "success_lift":
            s[name] = check_number(v, p, 0.001, 0.5)
        elif name == "settle_time":
            s[name] = check_number(v, p, 0.0, 30.0)
        elif name == "trial_timeout":
            s[name] = check_number(v, p, 1.0, 7200.0)
        elif name == "seed":
            s[name] = check_number(v, p, 0, 2 ** 31 - 1, integer=True)
    return s


def trial_seed(scenario_seed: int, index: int) -> int:
    """Per-trial seed in [0, 2^31): a hash of the scenario seed and the trial index."""
    h = hashlib.sha256(("%d/%d" % (scenario_seed, index)).encode()).digest()
    return int.from_bytes(h[:4], "big") & 0x7FFFFFFF


def _object_list(v, path):
    if not isinstance(v, list) or not v:
        raise ValueError("%s: expected a non-empty list" % path)
    return [_object_id(o, "%s[%d]" % (path, i)) for i, o in enumerate(v)]


def _specs_of_block(block, path):
    """(spec dict, path) for every trial of a block with `trials`, `grid` or `random`."""
    kinds = [k for k in ("trials", "grid", "random") if k in block]
    if len(kinds) != 1:
        raise ValueError("%s: give exactly one of 'trials', 'grid' or 'random'"
                         % (path or "scenario"))
    pre = path + "." if path else ""
    if kinds[0] == "trials":
        trials = block["trials"]
        if not isinstance(trials, list) or not trials:
            raise ValueError("%strials: expected a non-empty list of trials" % pre)
        return [(t, "%strials[%d]" % (pre, i)) for i, t in enumerate(trials)]
    if kinds[0] == "random":
        gen, gp = block["random"], pre + "random"
        check_fields(gen, RANDOM_FIELDS, gp)
        for req in RANDOM_FIELDS:
            if req not in gen:
                raise ValueError("%s.%s: missing (required)" % (gp, req))
        objects = _object_list(gen["objects"], gp + ".objects")
        n = check_number(gen["per_object"], gp + ".per_object", 1, 1000, integer=True)
        return [({"object": o, "position": "random"},
                 "%s(objects[%d], #%d)" % (gp, oi, k))
                for oi, o in enumerate(objects) for k in range(n)]
    grid, gp = block["grid"], pre + "grid"
    check_fields(grid, GRID_FIELDS, gp)
    for req in GRID_FIELDS:
        if req not in grid:
            raise ValueError("%s.%s: missing (required)" % (gp, req))
        if not isinstance(grid[req], list) or not grid[req]:
            raise ValueError("%s.%s: expected a non-empty list" % (gp, req))
    objects = _object_list(grid["objects"], gp + ".objects")
    xs = [check_number(x, "%s.x[%d]" % (gp, i)) for i, x in enumerate(grid["x"])]
    ys = [check_number(y, "%s.y[%d]" % (gp, i)) for i, y in enumerate(grid["y"])]
    specs = []
    for oi, o in enumerate(objects):
        for yi, y in enumerate(ys):
            for xi, x in enumerate(xs):
                specs.append(({"object": o, "position": [x, y]},
                              "%s(objects[%d], x[%d], y[%d])" % (gp, oi, xi, yi)))
    return specs


def _sweep(v, path, block_settings):
    """Validated sweep mapping -> dict(parameter, direction (label, 6-tuple), magnitudes,
    unit, scale, modes)."""
    if not isinstance(v, dict):
        raise ValueError("%s: expected a mapping {parameter, direction, magnitudes, ...}, got %r"
                         % (path, v))
    check_fields(v, SWEEP_FIELDS, path)
    for req in ("parameter", "direction", "magnitudes"):
        if req not in v:
            raise ValueError("%s.%s: missing (required)" % (path, req))
    param = v["parameter"]
    if param not in SWEEP_PARAMETERS:
        raise ValueError("%s.parameter: %r is not one of %s"
                         % (path, param, ", ".join(SWEEP_PARAMETERS)))
    d = v["direction"]
    if isinstance(d, str):
        if d not in SWEEP_DIRECTIONS:
            raise ValueError("%s.direction: unknown direction %r (known: %s, or 6 numbers)"
                             % (path, d, ", ".join(SWEEP_DIRECTIONS)))
        label, step = d, tuple(float(x) for x in SWEEP_DIRECTIONS[d])
    else:
        step = check_pose6(d, path + ".direction")
        if not any(step):
            raise ValueError("%s.direction: the step is all zeros" % path)
        label = " ".join("%g" % x for x in step)
    mags = v["magnitudes"]
    if not isinstance(mags, list) or not mags or len(mags) > MAX_SWEEP_MAGNITUDES:
        raise ValueError("%s.magnitudes: expected a list of 1 to %d numbers (m or rad)"
                         % (path, MAX_SWEEP_MAGNITUDES))
    rotation = not any(step[:3])
    limit = math.pi if rotation else 0.5
    mags = [check_number(m, "%s.magnitudes[%d]" % (path, i), 0.0, limit)
            for i, m in enumerate(mags)]
    if len(set(mags)) != len(mags):
        raise ValueError("%s.magnitudes: a magnitude is given twice" % path)
    unit = v.get("unit", "deg" if rotation else "cm")
    if unit not in SWEEP_UNITS:
        raise ValueError("%s.unit: %r is not one of %s" % (path, unit, ", ".join(SWEEP_UNITS)))
    if (unit in ("deg", "rad")) != rotation:
        raise ValueError("%s.unit: %r does not suit a %s direction"
                         % (path, unit, "rotational" if rotation else "translational"))
    modes = v.get("visual_feedback", block_settings["visual_feedback"])
    modes = modes if isinstance(modes, list) else [modes]
    if not modes:
        raise ValueError("%s.visual_feedback: expected true, false or a list of them" % path)
    modes = [check_bool(m, "%s.visual_feedback[%d]" % (path, i)) for i, m in enumerate(modes)]
    if len(set(modes)) != len(modes):
        raise ValueError("%s.visual_feedback: a mode is given twice" % path)
    return {"parameter": param, "direction": (label, step), "magnitudes": mags, "unit": unit,
            "scale": SWEEP_UNITS[unit], "modes": modes}


def magnitude_label(magnitude: float, unit: str) -> str:
    """A magnitude (m or rad) in its display unit, e.g. 0.08, 'cm' -> '8cm'."""
    return "%g%s" % (round(magnitude * SWEEP_UNITS[unit], 4), unit)


def _expand_sweep(gname, block, gpath, gset):
    """[(group name, block, path, settings, SweepPoint or None)] of one block: itself, or one
    entry per (mode, magnitude) of its sweep."""
    if "sweep" not in block:
        return [(gname, block, gpath, gset, None)]
    sp = (gpath + "." if gpath else "") + "sweep"
    sw = _sweep(block["sweep"], sp, gset)
    label, step = sw["direction"]
    out = []
    for mode in sw["modes"]:
        def at(m):
            s = dict(gset, visual_feedback=mode)
            s[sw["parameter"]] = tuple(round(b + m * d, 9)
                                       for b, d in zip(gset[sw["parameter"]], step))
            return s
        zero_stack = StackConfig(**{k: at(0.0)[k] for k in STACK_FIELDS})
        for m in sw["magnitudes"]:
            s = at(m)
            point = SweepPoint(gname, sw["parameter"], label, m, sw["unit"], sw["scale"], mode,
                               StackConfig(**{k: s[k] for k in STACK_FIELDS}), zero_stack)
            out.append(("%s/%s/%s" % (gname, mode_name(mode), magnitude_label(m, sw["unit"])),
                        block, gpath, s, point))
    return out


def parse_scenario(data: dict, name: str = "scenario", origin=None) -> Scenario:
    """Validate a loaded scenario mapping and expand it into the ordered list of trials.

    `origin` is the grid frame's origin in base_link (m); default: the table's
    (TableSpec.grid_origin, which resizing keeps). Raises ValueError naming the offending
    field."""
    origin = tuple(origin) if origin is not None else grid_origin()
    if data is None:
        data = {}
    check_fields(data, SCENARIO_FIELDS, "")
    for k in ("name", "description"):
        if k in data and not isinstance(data[k], str):
            raise ValueError("%s: expected text, got %r" % (k, data[k]))
    top = _settings(data, [f for f in SCENARIO_FIELDS if f in DEFAULTS], "",
                    {k: v for k, v in DEFAULTS.items()})

    if "groups" in data:
        if any(k in data for k in ("trials", "grid", "random", "sweep")):
            raise ValueError("groups: give either 'groups' or top-level 'trials'/'grid'/'random'"
                             "/'sweep', not both (a group may have a sweep)")
        groups = data["groups"]
        if not isinstance(groups, list) or not groups:
            raise ValueError("groups: expected a non-empty list of groups")
        blocks = []
        for gi, g in enumerate(groups):
            gp = "groups[%d]" % gi
            check_fields(g, GROUP_FIELDS, gp)
            gname = g.get("name", "group%d" % gi)
            if not isinstance(gname, str) or not gname:
                raise ValueError("%s.name: expected text, got %r" % (gp, gname))
            blocks.append((gname, g, gp, _settings(g, GROUP_FIELDS, gp, top)))
        names = [b[0] for b in blocks]
        dup = [n for n in names if names.count(n) > 1]
        if dup:
            raise ValueError("groups: name %r used twice" % dup[0])
    else:
        blocks = [(data.get("name", name), data, "", top)]

    expanded = [e for b in blocks for e in _expand_sweep(*b)]
    names = [e[0] for e in expanded]
    dup = [n for n in names if names.count(n) > 1]
    if dup:
        raise ValueError("groups: name %r made twice (a sweep's group names are "
                         "<name>/<mode>/<magnitude>)" % dup[0])
    sweep_points = {e[0]: e[4] for e in expanded if e[4] is not None}
    trials = []
    for gname, block, gpath, gset, _point in expanded:
        for spec, tpath in _specs_of_block(block, gpath):
            check_fields(spec, TRIAL_FIELDS, tpath)
            if "object" not in spec:
                raise ValueError("%s.object: missing (required)" % tpath)
            oid = _object_id(spec["object"], tpath + ".object")
            _class_matches(spec, oid, tpath)
            if "position" not in spec:
                raise ValueError("%s.position: missing (required)" % tpath)
            pos0 = _position_or_random(spec["position"], tpath + ".position")
            tset = _settings(spec, [f for f in TRIAL_FIELDS if f in DEFAULTS], tpath, gset)
            table = table_spec(tset["table_height"], tset["table_size"])
            for rep in range(gset["repetitions"]):
                index = len(trials)
                seed = trial_seed(top["seed"], index)
                target, distractors = _place(oid, pos0, tset, table, origin,
                                             random.Random(seed), tpath)
                stack = StackConfig(**{k: tset[k] for k in STACK_FIELDS})
                trials.append(Trial(index, gname, rep, seed, oid, OBJECTS[oid].class_name,
                                    target.position, target.yaw, distractors, stack,
                                    tset["success_lift"], tset["settle_time"],
                                    tset["trial_timeout"], round(table.height, 6),
                                    (round(table.width, 6), round(table.depth, 6))))
    return Scenario(name=data.get("name", name), description=data.get("description", ""),
                    table_height=top["table_height"], seed=top["seed"], trials=trials,
                    source=data, sweep_points=sweep_points)


# ---------------------------------------------------------------------------------- placement
def _draw_in(object_id, region, origin, table, rng, path):
    """Uniform grid-frame position (m) of object_id in region cut to the table limits."""
    x0, x1, y0, y1 = table_limits(object_id, origin, table)
    (rx0, rx1), (ry0, ry1) = region
    lo_x, hi_x, lo_y, hi_y = max(x0, rx0), min(x1, rx1), max(y0, ry0), min(y1, ry1)
    if lo_x > hi_x or lo_y > hi_y:
        raise ValueError("%s: the region x [%.3f, %.3f], y [%.3f, %.3f] m does not meet the "
                         "table (%.2f x %.2f m) for %s" % (path, rx0, rx1, ry0, ry1, table.width,
                                                           table.depth, object_id))
    return (rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y))


def _conflict(oid, pos, placed, origin):
    """Why `oid` at `pos` may not join `placed` ([(label, Placement)], the target first), or
    None. Rules: footprints + MIN_GAP apart; same class as the target: SAME_CLASS_MARGIN
    farther from the robot."""
    for label, other in placed:
        gap = math.hypot(pos[0] - other.position[0], pos[1] - other.position[1])
        if gap < footprint_radius(oid) + footprint_radius(other.object) + MIN_GAP:
            return "overlaps %s (%.3f m apart)" % (label, gap)
    if placed:
        target = placed[0][1]
        if OBJECTS[oid].class_name == OBJECTS[target.object].class_name:
            d, dt = robot_distance(pos, origin), robot_distance(target.position, origin)
            if d < dt + SAME_CLASS_MARGIN:
                return ("has the target's class %r and is %.3f m from the robot, not %.2f m "
                        "farther than the target (%.3f m): the target must be the nearest of "
                        "its class" % (OBJECTS[oid].class_name, d, SAME_CLASS_MARGIN, dt))
    return None


def _place(oid, pos0, tset, table, origin, rng, path):
    """(target Placement, distractor Placements) of one trial, drawn from `rng` (see the
    module docstring for the order and the rules)."""
    region = tset["region"]
    dspec = tset["distractors"]
    fixed = [(i, d) for i, d in enumerate(dspec)
             if isinstance(dspec, tuple) and d.position != "random"]
    for i, d in fixed:
        _on_table(d.object, d.position, "%s.distractors[%d].position" % (path, i), origin, table)
    # the target
    if pos0 == "random":
        for _ in range(MAX_DRAWS):
            pos = _draw_in(oid, region, origin, table, rng, path + ".position")
            probe = Placement(oid, pos)
            if all(_conflict(d.object, d.position, [("the target", probe)], origin) is None
                   for _, d in fixed):
                break
        else:
            raise ValueError("%s.position: no random position in %d draws keeps clear of the "
                             "explicit distractors" % (path, MAX_DRAWS))
    else:
        j = tset["position_jitter"]
        pos = pos0 if j == 0 else (pos0[0] + rng.uniform(-j, j), pos0[1] + rng.uniform(-j, j))
        _on_table(oid, pos, path + ".position", origin, table)
    yaw = tset["yaw"] if tset["yaw"] != "random" else rng.uniform(-math.pi, math.pi)
    target = Placement(oid, (round(pos[0], 6), round(pos[1], 6)), round(yaw, 6))
    placed = [("the target", target)]
    # the distractors, in order
    if isinstance(dspec, dict):
        lo, hi = dspec["count"]
        n = rng.randint(lo, hi)
        wanted = [(dspec["objects"], "random", "random") for _ in range(n)]   # pool: drawn below
        wanted_paths = ["%s.distractors(draw %d)" % (path, k) for k in range(n)]
    else:
        wanted = [(d.object, d.position, d.yaw) for d in dspec]
        wanted_paths = ["%s.distractors[%d]" % (path, k) for k in range(len(dspec))]
    out = []
    for k, ((d_oid, d_pos, d_yaw), dp) in enumerate(zip(wanted, wanted_paths)):
        pool = d_oid if isinstance(d_oid, tuple) else None
        if d_pos == "random":
            for _ in range(MAX_DRAWS):
                if pool is not None:        # a pool draw: object and position redrawn together
                    d_oid = rng.choice(pool)
                cand = _draw_in(d_oid, region, origin, table, rng, dp + ".position")
                if _conflict(d_oid, cand, placed, origin) is None:
                    break
            else:
                raise ValueError("%s.position: no free random position for %s in %d draws "
                                 "(region too small or too crowded)"
                                 % (dp, "/".join(pool) if pool else d_oid, MAX_DRAWS))
        else:
            cand = d_pos
            why = _conflict(d_oid, cand, placed, origin)
            if why is not None:
                raise ValueError("%s.position: %s %s" % (dp, d_oid, why)
                                 if "overlaps" in why else "%s.object: %s %s" % (dp, d_oid, why))
        yaw_k = d_yaw if d_yaw != "random" else rng.uniform(-math.pi, math.pi)
        p = Placement(d_oid, (round(cand[0], 6), round(cand[1], 6)), round(yaw_k, 6))
        placed.append(("distractors[%d]" % k, p))
        out.append(p)
    return target, tuple(out)


MAX_SCENARIO_BYTES = 1 << 20   # a scenario file's size limit; the built-in ones are < 10 kB
MAX_YAML_NODES = 100000        # YAML nodes after expanding aliases (built-in: < 2000)
MAX_MESSAGE = 270              # characters of an error message (one line)


def short_message(text: str, limit: int = MAX_MESSAGE, word: int = 0) -> str:
    """`text` as one line of at most `limit` characters (whitespace runs -> one space, the
    middle cut out; with `word`, each longer word is cut to about that length first, so a huge
    value does not push out the field name), so an odd file or value never floods the terminal."""
    text = " ".join(str(text).split())
    if word:
        text = re.sub(r"\S{%d,}" % (word + 1),
                      lambda m: m.group()[:word // 2] + "..." + m.group()[-(word // 2):], text)
    if len(text) <= limit:
        return text
    head = 2 * (limit - 5) // 3              # the start names the file and the field
    return text[:head] + " ... " + text[-(limit - 5 - head):]


class _ScenarioLoader(yaml.SafeLoader):
    """SafeLoader that refuses a document whose aliases would expand past MAX_YAML_NODES nodes
    (a "billion laughs" bomb: small as a graph, huge once walked or printed) or that refers to
    itself. Aliases as such stay allowed: the built-in scenarios share placements with them."""

    def compose_document(self):
        node = super().compose_document()
        _check_expansion(node, MAX_YAML_NODES)
        return node


def _yaml_children(node):
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    return []


def _check_expansion(root, limit):
    """ValueError if the node graph below `root`, aliases expanded, has more than `limit` nodes
    or a cycle. Linear in the graph's size: each shared node's expanded size is counted once."""
    sizes, on_path = {}, set()
    stack = [(root, False)]
    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            on_path.discard(key)
            sizes[key] = 1 + sum(sizes[id(c)] for c in _yaml_children(node))
            if sizes[key] > limit:
                raise ValueError("YAML aliases expand to more than %d nodes (an alias bomb?); "
                                 "refused" % limit)
            continue
        if key in sizes:
            continue
        on_path.add(key)
        stack.append((node, True))
        for c in _yaml_children(node):
            if id(c) in on_path:
                raise ValueError("a YAML alias refers to its own anchor; refused")
            if id(c) not in sizes:
                stack.append((c, False))


def _yaml_problem(e: yaml.YAMLError) -> str:
    """PyYAML's multi-line message -> its problem and position."""
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None) or getattr(e, "context", None)
    if problem and mark is not None:
        return "%s (line %d, column %d)" % (problem, mark.line + 1, mark.column + 1)
    return str(e)


def read_scenario_yaml(path: str):
    """The YAML document of the scenario file `path` (plain data). ValueError with one short
    line naming the file and the problem: not a file, unreadable, too large, not UTF-8, not
    valid YAML, an alias bomb or a document nested too deeply."""
    name = short_message(path, 120)
    if os.path.isdir(path):
        raise ValueError("scenario %s: is a directory, not a YAML file" % name)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_SCENARIO_BYTES + 1)
    except OSError as e:
        raise ValueError("scenario %s: cannot read it: %s" % (name, e.strerror or e))
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ValueError("scenario %s: larger than %d bytes; refused" % (name, MAX_SCENARIO_BYTES))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ValueError("scenario %s: not UTF-8 text (byte 0x%02x at offset %d)"
                         % (name, raw[e.start], e.start))
    try:
        return yaml.load(text, Loader=_ScenarioLoader)
    except yaml.YAMLError as e:
        raise ValueError(short_message("scenario %s: not valid YAML: %s"
                                       % (name, _yaml_problem(e))))
    except ValueError as e:
        raise ValueError("scenario %s: %s" % (name, e))
    except RecursionError:
        raise ValueError("scenario %s: YAML nested too deeply; refused" % name)


def load_scenario(path: str, origin=None) -> Scenario:
    """Read and validate a scenario YAML file (see the module docstring). Raises ValueError with
    one line of at most MAX_MESSAGE characters that names the file."""
    data = read_scenario_yaml(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    try:
        return parse_scenario(data, stem, origin)
    except ValueError as e:
        raise ValueError(short_message("scenario %s: %s" % (short_message(path, 120),
                                                            short_message(e, word=40))))


def resolve_scenario(name: str) -> str:
    """A path as given, else config/scenarios/NAME(.yaml) of the package; ValueError if neither."""
    if os.path.exists(name):
        return name
    for cand in (os.path.join(SCENARIO_DIR, name), os.path.join(SCENARIO_DIR, name + ".yaml")):
        if os.path.exists(cand):
            return cand
    raise ValueError("scenario %r: no such file (built-in: %s)" % (
        name, ", ".join(sorted(f[:-5] for f in os.listdir(SCENARIO_DIR) if f.endswith(".yaml")))
        if os.path.isdir(SCENARIO_DIR) else "none"))
