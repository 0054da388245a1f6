"""Benchmark scenarios (ROS-free): the YAML schema, its validation and the expansion into trials.

A scenario is a YAML path or the name of one in config/scenarios/ (`resolve_scenario`);
`load_scenario` validates it and expands it into the ordered list of `trial.Trial`s that the
runner (`benchmark_runner`) schedules and `nodes/scene_loader` places on the simulated table.

Scenario YAML (every length in m, angle in rad, time in s)::

    name: erl_grasping            # optional; default: the file's stem
    description: "..."            # optional, free text
    table_height: 0.74            # m, must match the simulated table (TableSpec.height)
    seed: 1                       # int; per-trial seeds derive from it and the trial index
    repetitions: 1                # each trial is run this many times (also per group)
    success_lift: 0.02            # m, success when the object rose MORE than this (reference, RSBB)
    settle_time: 0.5              # s sim time between spawning and the grasp request
    trial_timeout: 600            # s WALL time for one grasp request before the trial is ABORTED
    # stack configuration (scenario default; a group or a trial may override each one):
    arm_mount_error: "0 0 0 0 0 0"     # "x y z roll pitch yaw" (m, rad) or a list of 6 numbers
    camera_mount_error: "0 0 0 0 0 0"
    visual_feedback: true              # false = the open-loop baseline
    target_tracking: false
    stopping_distance: 0.005           # m
    servo_gain: ""                     # "" = the servo's default, else a number (1/s)
    # placement defaults (a group or a trial may override):
    yaw: 0.0                      # rad, or "random" (uniform in [-pi, pi) from the trial seed)
    position_jitter: 0.0          # m, uniform in [-j, j] on x and y from the trial seed
    distractors:                  # objects placed beside the target, not to be grasped
      - {object: orange, position: [0.25, 0.30], yaw: 0.0}
    # then exactly one of:
    trials:                       # explicit list
      - {object: water_bottle, class: bottle, position: [0.0, 0.10], yaw: 0.0}
    grid:                         # generator: every object at every (x, y), object-major order
      objects: [water_bottle, tall_mug, coffee_cup, espresso_cup, orange]
      x: [-0.125, 0.0, 0.125]     # m, table grid frame (x to the robot's left)
      y: [0.0, 0.10, 0.20]        # m, away from the robot; positions ordered y, then x
    groups:                       # several blocks, each with its own overrides and trials/grid
      - {name: open_loop, visual_feedback: false, trials: [...]}
      - {name: grid, grid: {...}}

A trial's `class`, when given, must be the object's class. Unknown fields, wrong types, unknown
objects, positions off the table (with the object's half-width + 1 cm margin, the simulator's own
rule) and distractors that overlap the target or share its class are refused with a ValueError
naming the field, e.g. ``trials[3].object: unknown object 'mug' (known: ...)``.
"""
import hashlib
import math
import os
import random
from dataclasses import dataclass, field
from typing import List, Tuple

import yaml

from vs_grasping import PACKAGE_ROOT
from vs_grasping.bench.field_checks import (check_bool, check_fields, check_number, check_pose6,
                                            check_position, check_yaw, is_number)
from vs_grasping.bench.trial import Placement, StackConfig, Trial
from vs_grasping.sim.objects import OBJECTS, TableSpec

SCENARIO_DIR = os.path.join(PACKAGE_ROOT, "config", "scenarios")   # the built-in scenarios

STACK_FIELDS = ("arm_mount_error", "camera_mount_error", "visual_feedback", "target_tracking",
                "stopping_distance", "servo_gain")
PLACEMENT_FIELDS = ("yaw", "position_jitter", "distractors")
SCENARIO_FIELDS = ("name", "description", "table_height", "seed", "repetitions", "success_lift",
                   "settle_time", "trial_timeout") + STACK_FIELDS + PLACEMENT_FIELDS + (
                       "trials", "grid", "groups")
GROUP_FIELDS = ("name", "repetitions") + STACK_FIELDS + PLACEMENT_FIELDS + ("trials", "grid")
TRIAL_FIELDS = ("object", "class", "position") + STACK_FIELDS + PLACEMENT_FIELDS
GRID_FIELDS = ("objects", "x", "y")
DISTRACTOR_FIELDS = ("object", "class", "position", "yaw")

DEFAULTS = {
    "table_height": 0.74, "seed": 0, "repetitions": 1, "success_lift": 0.02, "settle_time": 0.5,
    "trial_timeout": 600.0, "arm_mount_error": (0.0,) * 6, "camera_mount_error": (0.0,) * 6,
    "visual_feedback": True, "target_tracking": False, "stopping_distance": 0.005,
    "servo_gain": "", "yaw": 0.0, "position_jitter": 0.0, "distractors": (),
}


# ---------------------------------------------------------------------------------- geometry
def grid_origin() -> Tuple[float, float]:
    """base_link xy (m) of the table grid frame's origin, from the simulator's own config."""
    from vs_grasping.sim.simulator import SimConfig      # lazy: pulls in pybullet
    return tuple(float(v) for v in SimConfig().grid_origin)


def table_limits(object_id: str, origin=None, table: TableSpec = TableSpec()):
    """Allowed (x_min, x_max, y_min, y_max) of `object_id`'s centre in the table grid frame, m:
    the table top less the object's half-width + 1 cm (the simulator's spawn rule)."""
    gx, gy = origin if origin is not None else grid_origin()
    margin = OBJECTS[object_id].width / 2 + 0.01
    # grid x = base y - gy, grid y = base x - gx
    return (table.centre_y - table.width / 2 + margin - gy,
            table.centre_y + table.width / 2 - margin - gy,
            table.near_edge_x + margin - gx,
            table.near_edge_x + table.depth - margin - gx)


@dataclass
class Scenario:
    """A validated scenario: its trials in run order and the YAML it came from."""
    name: str
    description: str
    table_height: float
    seed: int
    trials: List[Trial] = field(default_factory=list)
    source: dict = field(default_factory=dict)          # the YAML as loaded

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


def _on_table(object_id, pos, path, origin):
    x0, x1, y0, y1 = table_limits(object_id, origin)
    if not (x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1):
        raise ValueError("%s: (%.3f, %.3f) m is off the table for %s (allowed x in [%.3f, %.3f], "
                         "y in [%.3f, %.3f] m, grid frame)" % (path, pos[0], pos[1], object_id,
                                                              x0, x1, y0, y1))


def _stack_value(name, v, path):
    if name in ("arm_mount_error", "camera_mount_error"):
        return check_pose6(v, path)
    if name in ("visual_feedback", "target_tracking"):
        return check_bool(v, path)
    if name == "stopping_distance":
        return check_number(v, path, 0.001, 0.1)
    if name == "servo_gain":
        if v == "" or v is None:
            return ""
        return "%g" % check_number(v, path, 0.0)
    raise AssertionError(name)


def _distractors(v, path, origin):
    if not isinstance(v, (list, tuple)):
        raise ValueError("%s: expected a list of {object, position, yaw}, got %r" % (path, v))
    out = []
    for i, d in enumerate(v):
        p = "%s[%d]" % (path, i)
        check_fields(d, DISTRACTOR_FIELDS, p)
        for req in ("object", "position"):
            if req not in d:
                raise ValueError("%s.%s: missing (required)" % (p, req))
        oid = _object_id(d["object"], p + ".object")
        _class_matches(d, oid, p)
        pos = check_position(d["position"], p + ".position")
        _on_table(oid, pos, p + ".position", origin)
        yaw = d.get("yaw", 0.0)
        if not is_number(yaw):
            raise ValueError("%s.yaw: expected a number (rad), got %r" % (p, yaw))
        out.append(Placement(oid, pos, float(yaw)))
    return tuple(out)


def _settings(d, names, path, inherited, origin):
    """Validated values of the inheritable fields present in mapping `d`, over `inherited`."""
    s = dict(inherited)
    pre = path + "." if path else ""
    for name in names:
        if name not in d:
            continue
        v, p = d[name], pre + name
        if name in STACK_FIELDS:
            s[name] = _stack_value(name, v, p)
        elif name == "yaw":
            s[name] = check_yaw(v, p)
        elif name == "position_jitter":
            s[name] = check_number(v, p, 0.0, 0.05)
        elif name == "distractors":
            s[name] = _distractors(v, p, origin)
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


def _specs_of_block(block, path):
    """(object, spec dict, path) for every trial of a block with `trials` or `grid`."""
    has_trials, has_grid = "trials" in block, "grid" in block
    if has_trials == has_grid:
        raise ValueError("%s: give exactly one of 'trials' or 'grid'" % (path or "scenario"))
    pre = path + "." if path else ""
    if has_trials:
        trials = block["trials"]
        if not isinstance(trials, list) or not trials:
            raise ValueError("%strials: expected a non-empty list of trials" % pre)
        return [(t, "%strials[%d]" % (pre, i)) for i, t in enumerate(trials)]
    grid, gp = block["grid"], pre + "grid"
    check_fields(grid, GRID_FIELDS, gp)
    for req in GRID_FIELDS:
        if req not in grid:
            raise ValueError("%s.%s: missing (required)" % (gp, req))
        if not isinstance(grid[req], list) or not grid[req]:
            raise ValueError("%s.%s: expected a non-empty list" % (gp, req))
    objects = [_object_id(o, "%s.objects[%d]" % (gp, i)) for i, o in enumerate(grid["objects"])]
    xs = [check_number(x, "%s.x[%d]" % (gp, i)) for i, x in enumerate(grid["x"])]
    ys = [check_number(y, "%s.y[%d]" % (gp, i)) for i, y in enumerate(grid["y"])]
    specs = []
    for oi, o in enumerate(objects):
        for yi, y in enumerate(ys):
            for xi, x in enumerate(xs):
                specs.append(({"object": o, "position": [x, y]},
                              "%s(objects[%d], x[%d], y[%d])" % (gp, oi, xi, yi)))
    return specs


def parse_scenario(data: dict, name: str = "scenario", origin=None) -> Scenario:
    """Validate a loaded scenario mapping and expand it into the ordered list of trials.

    `origin` is the grid frame's origin in base_link (m); default: the simulator's. Raises
    ValueError naming the offending field."""
    origin = origin if origin is not None else grid_origin()
    if data is None:
        data = {}
    check_fields(data, SCENARIO_FIELDS, "")
    th = check_number(data.get("table_height", DEFAULTS["table_height"]), "table_height",
                      0.0, 2.0)
    if abs(th - TableSpec().height) > 1e-3:
        raise ValueError("table_height: %.3f m, but the simulated table is %.3f m high"
                         % (th, TableSpec().height))
    for k in ("name", "description"):
        if k in data and not isinstance(data[k], str):
            raise ValueError("%s: expected text, got %r" % (k, data[k]))
    top = _settings(data, [f for f in SCENARIO_FIELDS if f in DEFAULTS], "",
                    {k: v for k, v in DEFAULTS.items()}, origin)

    if "groups" in data:
        if "trials" in data or "grid" in data:
            raise ValueError("groups: give either 'groups' or top-level 'trials'/'grid', not both")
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
            blocks.append((gname, g, gp, _settings(g, GROUP_FIELDS, gp, top, origin)))
        names = [b[0] for b in blocks]
        dup = [n for n in names if names.count(n) > 1]
        if dup:
            raise ValueError("groups: name %r used twice" % dup[0])
    else:
        blocks = [(data.get("name", name), data, "", top)]

    trials = []
    for gname, block, gpath, gset in blocks:
        for spec, tpath in _specs_of_block(block, gpath):
            check_fields(spec, TRIAL_FIELDS, tpath)
            if "object" not in spec:
                raise ValueError("%s.object: missing (required)" % tpath)
            oid = _object_id(spec["object"], tpath + ".object")
            _class_matches(spec, oid, tpath)
            if "position" not in spec:
                raise ValueError("%s.position: missing (required)" % tpath)
            pos0 = check_position(spec["position"], tpath + ".position")
            tset = _settings(spec, [f for f in TRIAL_FIELDS if f in DEFAULTS], tpath, gset,
                             origin)
            for rep in range(gset["repetitions"]):
                index = len(trials)
                seed = trial_seed(top["seed"], index)
                rng = random.Random(seed)
                j = tset["position_jitter"]
                pos = pos0 if j == 0 else (pos0[0] + rng.uniform(-j, j),
                                           pos0[1] + rng.uniform(-j, j))
                _on_table(oid, pos, tpath + ".position", origin)
                yaw = tset["yaw"] if tset["yaw"] != "random" else rng.uniform(-math.pi, math.pi)
                _check_distractors(oid, pos, tset["distractors"], tpath)
                stack = StackConfig(**{k: tset[k] for k in STACK_FIELDS})
                trials.append(Trial(index, gname, rep, seed, oid, OBJECTS[oid].class_name,
                                    (round(pos[0], 6), round(pos[1], 6)), round(yaw, 6),
                                    tset["distractors"], stack, tset["success_lift"],
                                    tset["settle_time"], tset["trial_timeout"]))
    return Scenario(name=data.get("name", name), description=data.get("description", ""),
                    table_height=th, seed=top["seed"], trials=trials, source=data)


def _check_distractors(oid, pos, distractors, path):
    placed = [Placement(oid, pos)] + list(distractors)
    for i, d in enumerate(distractors):
        if OBJECTS[d.object].class_name == OBJECTS[oid].class_name:
            raise ValueError("%s.distractors[%d].object: %s has the target's class %r (the "
                             "grasp would be ambiguous)" % (path, i, d.object,
                                                            OBJECTS[oid].class_name))
        for j, other in enumerate(placed[:i + 1]):
            gap = math.hypot(d.position[0] - other.position[0], d.position[1] - other.position[1])
            if gap < (OBJECTS[d.object].width + OBJECTS[other.object].width) / 2 + 0.01:
                what = "the target" if j == 0 else "distractors[%d]" % (j - 1)
                raise ValueError("%s.distractors[%d].position: overlaps %s (%.3f m apart)"
                                 % (path, i, what, gap))


def load_scenario(path: str, origin=None) -> Scenario:
    """Read and validate a scenario YAML file (see the module docstring). Raises ValueError."""
    with open(path) as f:
        try:
            data = yaml.safe_load(f)
        except yaml.YAMLError as e:
            raise ValueError("%s: not valid YAML: %s" % (path, e))
    stem = os.path.splitext(os.path.basename(path))[0]
    return parse_scenario(data, stem, origin)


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
