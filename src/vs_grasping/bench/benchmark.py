"""Grasping benchmark core (ROS-free): scenarios, trial expansion, scoring, summary, outputs.

The runner (`benchmark_runner`, `rosrun vs_grasping benchmark`) and its workers
(`benchmark_worker`) do the ROS side; everything that decides *what* is run and *how it is
scored* lives here, so it is unit-tested without a master.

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

Scoring is a motion-capture referee: the object's lift height is the highest rise of its centre
(the middle of its axis, so an object that tips over does not count as lifted) above its settled
height, from ground truth polled during the grasp; success when it exceeds `success_lift` (2 cm);
`success_3cm` is the ERL referee box's 3 cm criterion.
"""
import csv
import hashlib
import json
import math
import os
import random
import statistics
from dataclasses import asdict, dataclass, field
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import yaml

from vs_grasping.sim.objects import OBJECTS, TableSpec

RESULTS_FILE = "results.json"
TRIALS_JSONL = "trials.jsonl"          # one finished trial per line, appended as they finish
SUMMARY_MD = "summary.md"
HEATMAP_PNG = "grid_heatmap.png"
SCENARIO_COPY = "scenario.yaml"

SUCCESS = 0
ABORTED = -14                          # GraspObject.ABORTED; harness failures use it too
ERL_LIFT = 0.03                        # m, the ERL referee box script's criterion
Z95 = 1.959963984540054                # two-sided 95% normal quantile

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

# Result record keys required by DESIGN.md (more are added).
RESULT_KEYS = ("object", "class", "position", "yaw", "visual_feedback", "arm_mount_error",
               "success", "code", "lift_height", "final_error", "servo_time", "episode_time",
               "recoveries", "log")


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


# ---------------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class StackConfig:
    """What a launched grasp stack is configured with; trials with equal configs share a stack."""
    arm_mount_error: Tuple[float, ...] = (0.0,) * 6     # m, m, m, rad, rad, rad
    camera_mount_error: Tuple[float, ...] = (0.0,) * 6
    visual_feedback: bool = True
    target_tracking: bool = False
    stopping_distance: float = 0.005                    # m
    servo_gain: str = ""                                # "" = default, else 1/s as text

    def launch_args(self) -> List[str]:
        """`name:=value` arguments for sim_grasp.launch."""
        fmt = lambda v: " ".join("%g" % x for x in v)
        args = ["arm_mount_error:=%s" % fmt(self.arm_mount_error),
                "camera_mount_error:=%s" % fmt(self.camera_mount_error),
                "visual_feedback:=%s" % str(self.visual_feedback).lower(),
                "target_tracking:=%s" % str(self.target_tracking).lower(),
                "stopping_distance:=%g" % self.stopping_distance]
        if self.servo_gain != "":
            args.append("servo_gain:=%s" % self.servo_gain)
        return args


@dataclass(frozen=True)
class Placement:
    """One object on the table: catalogue id, grid-frame position (m) and yaw (rad)."""
    object: str
    position: Tuple[float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Trial:
    """One grasp attempt, fully resolved (no defaults left)."""
    index: int                                  # 0-based position in the expanded list
    group: str
    repetition: int                             # 0-based
    seed: int                                   # per-trial seed (derived, deterministic)
    object: str
    class_name: str
    position: Tuple[float, float]               # m, table grid frame (after jitter)
    yaw: float                                  # rad
    distractors: Tuple[Placement, ...]
    stack: StackConfig
    success_lift: float                         # m
    settle_time: float                          # s, sim
    trial_timeout: float                        # s, wall

    @property
    def dirname(self) -> str:
        """Folder of this trial's files under DIR/trials/: <index>_<object>_<x>_<y>."""
        return "%03d_%s_%.3f_%.3f" % (self.index, self.object, self.position[0], self.position[1])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["class"] = d.pop("class_name")
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Trial":
        d = dict(d)
        d["class_name"] = d.pop("class")
        d["position"] = tuple(d["position"])
        d["distractors"] = tuple(Placement(p["object"], tuple(p["position"]), p["yaw"])
                                 for p in d["distractors"])
        s = dict(d["stack"])
        s["arm_mount_error"] = tuple(s["arm_mount_error"])
        s["camera_mount_error"] = tuple(s["camera_mount_error"])
        d["stack"] = StackConfig(**s)
        return cls(**d)

    def key(self) -> str:
        """Fingerprint of everything that defines the trial (resume matches on it); the harness
        timeout is left out."""
        d = self.to_dict()
        d.pop("trial_timeout")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class Scenario:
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
def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _number(v, path, low=None, high=None, integer=False):
    if integer:
        if not isinstance(v, int) or isinstance(v, bool):
            raise ValueError("%s: expected an integer, got %r" % (path, v))
    elif not _is_number(v):
        raise ValueError("%s: expected a finite number, got %r" % (path, v))
    if low is not None and v < low:
        raise ValueError("%s: %r is below the minimum %r" % (path, v, low))
    if high is not None and v > high:
        raise ValueError("%s: %r is above the maximum %r" % (path, v, high))
    return int(v) if integer else float(v)


def _bool(v, path):
    if not isinstance(v, bool):
        raise ValueError("%s: expected true or false, got %r" % (path, v))
    return v


def _pose6(v, path):
    """'x y z roll pitch yaw' string or list of 6 numbers -> tuple of 6 floats (m, rad)."""
    if isinstance(v, str):
        parts = v.split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError("%s: expected 'x y z roll pitch yaw' (m, rad), got %r" % (path, v))
    elif isinstance(v, (list, tuple)):
        values = list(v)
    else:
        raise ValueError("%s: expected 'x y z roll pitch yaw' (m, rad), got %r" % (path, v))
    if len(values) != 6 or not all(_is_number(x) for x in values):
        raise ValueError("%s: expected 6 finite numbers (x y z roll pitch yaw, m and rad), got %r"
                         % (path, v))
    return tuple(float(x) for x in values)


def _check_fields(d, allowed, path):
    if not isinstance(d, dict):
        raise ValueError("%s: expected a mapping, got %r" % (path or "scenario", d))
    for k in d:
        if k not in allowed:
            raise ValueError("%s: unknown field %r (allowed: %s)"
                             % ((path + "." if path else "") + str(k), k, ", ".join(allowed)))


def _object_id(v, path):
    if not isinstance(v, str) or v not in OBJECTS:
        raise ValueError("%s: unknown object %r (known: %s)" % (path, v, ", ".join(OBJECTS)))
    return v


def _class_matches(d, object_id, path):
    if "class" in d and d["class"] != OBJECTS[object_id].class_name:
        raise ValueError("%s.class: %r does not match object %r (class %r)"
                         % (path, d["class"], object_id, OBJECTS[object_id].class_name))


def _position(v, path):
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(_is_number(x) for x in v)):
        raise ValueError("%s: expected [x, y] in m (table grid frame), got %r" % (path, v))
    return (float(v[0]), float(v[1]))


def _on_table(object_id, pos, path, origin):
    x0, x1, y0, y1 = table_limits(object_id, origin)
    if not (x0 <= pos[0] <= x1 and y0 <= pos[1] <= y1):
        raise ValueError("%s: (%.3f, %.3f) m is off the table for %s (allowed x in [%.3f, %.3f], "
                         "y in [%.3f, %.3f] m, grid frame)" % (path, pos[0], pos[1], object_id,
                                                              x0, x1, y0, y1))


def _yaw(v, path):
    if v == "random":
        return v
    if not _is_number(v):
        raise ValueError("%s: expected a number (rad) or 'random', got %r" % (path, v))
    return float(v)


def _stack_value(name, v, path):
    if name in ("arm_mount_error", "camera_mount_error"):
        return _pose6(v, path)
    if name in ("visual_feedback", "target_tracking"):
        return _bool(v, path)
    if name == "stopping_distance":
        return _number(v, path, 0.001, 0.1)
    if name == "servo_gain":
        if v == "" or v is None:
            return ""
        return "%g" % _number(v, path, 0.0)
    raise AssertionError(name)


def _distractors(v, path, origin):
    if not isinstance(v, (list, tuple)):
        raise ValueError("%s: expected a list of {object, position, yaw}, got %r" % (path, v))
    out = []
    for i, d in enumerate(v):
        p = "%s[%d]" % (path, i)
        _check_fields(d, DISTRACTOR_FIELDS, p)
        for req in ("object", "position"):
            if req not in d:
                raise ValueError("%s.%s: missing (required)" % (p, req))
        oid = _object_id(d["object"], p + ".object")
        _class_matches(d, oid, p)
        pos = _position(d["position"], p + ".position")
        _on_table(oid, pos, p + ".position", origin)
        yaw = d.get("yaw", 0.0)
        if not _is_number(yaw):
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
            s[name] = _yaw(v, p)
        elif name == "position_jitter":
            s[name] = _number(v, p, 0.0, 0.05)
        elif name == "distractors":
            s[name] = _distractors(v, p, origin)
        elif name == "repetitions":
            s[name] = _number(v, p, 1, 1000, integer=True)
        elif name == "success_lift":
            s[name] = _number(v, p, 0.001, 0.5)
        elif name == "settle_time":
            s[name] = _number(v, p, 0.0, 30.0)
        elif name == "trial_timeout":
            s[name] = _number(v, p, 1.0, 7200.0)
        elif name == "seed":
            s[name] = _number(v, p, 0, 2 ** 31 - 1, integer=True)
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
    _check_fields(grid, GRID_FIELDS, gp)
    for req in GRID_FIELDS:
        if req not in grid:
            raise ValueError("%s.%s: missing (required)" % (gp, req))
        if not isinstance(grid[req], list) or not grid[req]:
            raise ValueError("%s.%s: expected a non-empty list" % (gp, req))
    objects = [_object_id(o, "%s.objects[%d]" % (gp, i)) for i, o in enumerate(grid["objects"])]
    xs = [_number(x, "%s.x[%d]" % (gp, i)) for i, x in enumerate(grid["x"])]
    ys = [_number(y, "%s.y[%d]" % (gp, i)) for i, y in enumerate(grid["y"])]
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
    _check_fields(data, SCENARIO_FIELDS, "")
    th = _number(data.get("table_height", DEFAULTS["table_height"]), "table_height", 0.0, 2.0)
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
            _check_fields(g, GROUP_FIELDS, gp)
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
            _check_fields(spec, TRIAL_FIELDS, tpath)
            if "object" not in spec:
                raise ValueError("%s.object: missing (required)" % tpath)
            oid = _object_id(spec["object"], tpath + ".object")
            _class_matches(spec, oid, tpath)
            if "position" not in spec:
                raise ValueError("%s.position: missing (required)" % tpath)
            pos0 = _position(spec["position"], tpath + ".position")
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


# ---------------------------------------------------------------------------------- scoring
def center_point(position, quaternion_xyzw, object_id) -> Tuple[float, float, float]:
    """Middle of the object's axis (m, base_link) from the pose of its bottom-centre frame."""
    qx, qy, qz, qw = quaternion_xyzw
    axis = (2.0 * (qx * qz + qy * qw), 2.0 * (qy * qz - qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy))
    half = OBJECTS[object_id].height / 2.0
    return tuple(float(p) + a * half for p, a in zip(position, axis))


def center_height(position, quaternion_xyzw, object_id) -> float:
    """Height (m, base_link z) of the middle of the object's axis, given the pose of its
    bottom-centre frame: tipping over lowers it, lifting raises it."""
    return center_point(position, quaternion_xyzw, object_id)[2]


def lift_height(z_series: Iterable[float], z0: float) -> float:
    """Highest rise (m) of a height series above the settled height z0 (0 if it never rose)."""
    zs = [z for z in z_series if z is not None and math.isfinite(z)]
    return max([0.0] + [z - z0 for z in zs])


def is_lifted(lift: float, threshold: float) -> bool:
    """RSBB criterion: the object's height increased by MORE than `threshold` (m)."""
    return lift is not None and math.isfinite(lift) and lift > threshold


def wilson_interval(successes: int, n: int, z: float = Z95) -> Tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (0, 1) when n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def _finite_or_none(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def make_result(trial: Trial, raw: dict) -> dict:
    """The results.json record of one trial from the worker's raw measurements `raw`:

    grasp (the /grasp_object response as a dict, or None), abort (harness message or None),
    lift_height (m), initial_position (m, base_link), sim_time and wall_time (s), log and plot
    (paths relative to DIR), worker. Success is decided here, from the lift alone."""
    g = raw.get("grasp") or {}
    abort = raw.get("abort")
    lift = _finite_or_none(raw.get("lift_height"))
    scored = abort is None and lift is not None
    r = {
        "index": trial.index, "group": trial.group, "repetition": trial.repetition,
        "seed": trial.seed, "key": trial.key(),
        "object": trial.object, "class": trial.class_name, "position": list(trial.position),
        "yaw": trial.yaw, "distractors": [asdict(d) for d in trial.distractors],
        "visual_feedback": trial.stack.visual_feedback,
        "arm_mount_error": list(trial.stack.arm_mount_error),
        "camera_mount_error": list(trial.stack.camera_mount_error),
        "target_tracking": trial.stack.target_tracking,
        "stopping_distance": trial.stack.stopping_distance,
        "success": bool(scored and is_lifted(lift, trial.success_lift)),
        "success_3cm": bool(scored and is_lifted(lift, ERL_LIFT)),
        "code": int(g.get("code", ABORTED)) if abort is None else ABORTED,
        "code_name": str(g.get("code_name", "ABORTED")) if abort is None else "ABORTED",
        "message": str(g.get("message", "")) if abort is None else "benchmark: %s" % abort,
        "reported_success": bool(g.get("success", False)),
        "aborted_by_benchmark": abort is not None,
        "lift_height": lift if lift is not None else 0.0,
        "final_error": _finite_or_none(g.get("final_error")),
        "servo_time": _finite_or_none(g.get("servo_time")),
        "episode_time": _finite_or_none(g.get("duration")),
        "recoveries": int(g.get("recoveries", 0)),
        "recovery_log": list(g.get("recovery_log", [])),
        "log": raw.get("log", ""), "plot": raw.get("plot", ""),
        "ground_truth": raw.get("ground_truth", ""),
        "initial_position": raw.get("initial_position"),
        "min_hand_object_distance": _finite_or_none(raw.get("min_hand_object_distance")),
        "sim_time": _finite_or_none(raw.get("sim_time")) or 0.0,
        "wall_time": _finite_or_none(raw.get("wall_time")) or 0.0,
        "worker": raw.get("worker"),
    }
    return r


# ---------------------------------------------------------------------------------- summary
def _rate(results):
    n, k = len(results), sum(1 for r in results if r["success"])
    lo, hi = wilson_interval(k, n)
    return {"n": n, "successes": k, "success_rate": k / n if n else None,
            "ci95_low": lo, "ci95_high": hi}


def _mean(values):
    v = [x for x in values if x is not None]
    return statistics.fmean(v) if v else None


def _median(values):
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def position_key(position) -> str:
    """'x,y' with 3 decimals (m): the key of by_position."""
    return "%.3f,%.3f" % (position[0], position[1])


def summarize(results: Sequence[dict], with_groups: bool = True) -> dict:
    """Aggregate trial records (see make_result): rates with 95% Wilson intervals overall, by
    position (keys 'x,y' m), by object and (when there are several) by group; failure codes;
    mean/median final error (m, trials with a finite one); mean servo and episode time (s)."""
    results = list(results)
    overall = _rate(results)
    k3 = sum(1 for r in results if r["success_3cm"])
    lo3, hi3 = wilson_interval(k3, len(results))
    by_position, by_object = {}, {}
    for r in results:
        by_position.setdefault(position_key(r["position"]), []).append(r)
        by_object.setdefault(r["object"], []).append(r)
    failures, outcomes = {}, {}
    for r in results:
        outcomes[r["code_name"]] = outcomes.get(r["code_name"], 0) + 1
        if not r["success"]:
            name = r["code_name"] if r["code_name"] != "SUCCESS" else "SUCCESS_NOT_LIFTED"
            failures[name] = failures.get(name, 0) + 1
    s = {
        "n_trials": overall["n"], "n_success": overall["successes"],
        "success_rate": overall["success_rate"],
        "success_rate_ci95": [overall["ci95_low"], overall["ci95_high"]],
        "success_rate_3cm": k3 / len(results) if results else None,
        "success_rate_3cm_ci95": [lo3, hi3],
        "by_position": {k: dict(_rate(v), x=v[0]["position"][0], y=v[0]["position"][1])
                        for k, v in sorted(by_position.items(),
                                           key=lambda kv: (kv[1][0]["position"][1],
                                                           kv[1][0]["position"][0]))},
        "by_object": {k: dict(_rate(v), **{"class": v[0]["class"]})
                      for k, v in by_object.items()},
        "failure_codes": failures,
        "outcome_codes": outcomes,
        "reported_vs_scored_disagreements": sum(
            1 for r in results if r["reported_success"] != r["success"]),
        "aborted_by_benchmark": sum(1 for r in results if r["aborted_by_benchmark"]),
        "mean_final_error_m": _mean(r["final_error"] for r in results),
        "median_final_error_m": _median(r["final_error"] for r in results),
        "mean_lift_height_m": _mean(r["lift_height"] for r in results),
        "median_min_hand_object_distance_m": _median(r.get("min_hand_object_distance")
                                                     for r in results),
        "mean_servo_time_s": _mean(r["servo_time"] for r in results),
        "mean_episode_time_s": _mean(r["episode_time"] for r in results),
        "median_episode_time_s": _median(r["episode_time"] for r in results),
        "trial_sim_time_s": sum(r["sim_time"] for r in results),
        "trial_wall_time_s": sum(r["wall_time"] for r in results),
    }
    groups = list(dict.fromkeys(r["group"] for r in results))
    if with_groups and len(groups) > 1:
        s["by_group"] = {g: summarize([r for r in results if r["group"] == g], False)
                         for g in groups}
    return s


def _pct(rate):
    return "n/a" if rate is None else "%.1f%%" % (100 * rate)


def _cell(entry):
    if not entry or not entry["n"]:
        return "-"
    return "%s (%d/%d) [%.0f-%.0f%%]" % (_pct(entry["success_rate"]), entry["successes"],
                                         entry["n"], 100 * entry["ci95_low"],
                                         100 * entry["ci95_high"])


def position_table_md(summary: dict) -> str:
    """Markdown table like the reference's Table 6.1: rows y (far first), columns x (m)."""
    bp = summary["by_position"]
    xs = sorted({v["x"] for v in bp.values()})
    ys = sorted({v["y"] for v in bp.values()}, reverse=True)
    lines = ["| y (m) \\ x (m) | " + " | ".join("%.3f" % x for x in xs) + " |",
             "|---|" + "---|" * len(xs)]
    for y in ys:
        lines.append("| %.3f | " % y + " | ".join(_cell(bp.get(position_key((x, y))))
                                                  for x in xs) + " |")
    return "\n".join(lines)


def object_table_md(summary: dict) -> str:
    """Markdown table like the reference's Table 6.2: one column per object."""
    bo = summary["by_object"]
    order = [o for o in OBJECTS if o in bo] + [o for o in bo if o not in OBJECTS]
    return "\n".join(["| " + " | ".join(order) + " |", "|" + "---|" * len(order),
                      "| " + " | ".join(_cell(bo[o]) for o in order) + " |"])


def _fmt(v, scale=1.0, unit=""):
    return "n/a" if v is None else "%.1f%s" % (v * scale, unit)


def _summary_md_block(s: dict, heading: str) -> List[str]:
    lines = [heading, "",
             "Success (object raised > success_lift): **%s** (%d/%d), 95%% Wilson interval "
             "[%.1f%%, %.1f%%]; ERL 3 cm criterion: %s." % (
                 _pct(s["success_rate"]), s["n_success"], s["n_trials"],
                 100 * s["success_rate_ci95"][0], 100 * s["success_rate_ci95"][1],
                 _pct(s["success_rate_3cm"])), "",
             "By table position (cf. reference Table 6.1; success, count, 95% interval):", "",
             position_table_md(s), "",
             "By object (cf. reference Table 6.2):", "", object_table_md(s), "",
             "| metric | value |", "|---|---|",
             "| median final error (camera, mm) | %s |" % _fmt(s["median_final_error_m"], 1e3),
             "| mean final error (camera, mm) | %s |" % _fmt(s["mean_final_error_m"], 1e3),
             "| mean servo time (sim, s) | %s |" % _fmt(s["mean_servo_time_s"]),
             "| mean episode time (sim, s) | %s |" % _fmt(s["mean_episode_time_s"]),
             "| mean lift height (mm) | %s |" % _fmt(s["mean_lift_height_m"], 1e3),
             "| median closest hand point - object centre (ground truth, mm) | %s |"
             % _fmt(s["median_min_hand_object_distance_m"], 1e3),
             "| reported success but not lifted, or the reverse | %d |"
             % s["reported_vs_scored_disagreements"],
             "| aborted by the benchmark (stack died, timeout) | %d |"
             % s["aborted_by_benchmark"], ""]
    if s["failure_codes"]:
        lines += ["Failures by code:", "", "| code | count |", "|---|---|"]
        lines += ["| %s | %d |" % kv for kv in sorted(s["failure_codes"].items(),
                                                       key=lambda kv: -kv[1])]
        lines.append("")
    return lines


def summary_markdown(scenario_name: str, summary: dict, run: dict) -> str:
    """The Markdown summary: overall tables, then one block per group when there are several."""
    lines = ["# Benchmark `%s`" % scenario_name, "",
             "%d trials; wall time %.0f s with %s worker(s); sim time in trials %.0f s; "
             "real-time factor %.2f (sim s per wall s, all workers together)." % (
                 summary["n_trials"], run.get("wall_time_s", 0.0), run.get("workers", "?"),
                 summary["trial_sim_time_s"], run.get("real_time_factor") or 0.0), ""]
    lines += _summary_md_block(summary, "## All trials")
    for g, gs in summary.get("by_group", {}).items():
        lines += _summary_md_block(gs, "## Group `%s`" % g)
    return "\n".join(lines) + "\n"


def write_heatmap(summary: dict, path: str, title: str = "") -> str:
    """PNG heat map of the success rate on the table grid (x to the robot's left, far row on
    top), each cell annotated with successes/n; returns `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    bp = summary["by_position"]
    xs = sorted({v["x"] for v in bp.values()})
    ys = sorted({v["y"] for v in bp.values()}, reverse=True)
    grid = np.full((max(1, len(ys)), max(1, len(xs))), np.nan)
    fig, ax = plt.subplots(figsize=(1.6 * len(xs) + 2.0, 1.4 * len(ys) + 1.4))
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            e = bp.get(position_key((x, y)))
            if e and e["n"]:
                grid[i, j] = e["success_rate"]
                ax.text(j, i, "%d/%d\n%.0f%%" % (e["successes"], e["n"], 100 * e["success_rate"]),
                        ha="center", va="center", fontsize=11)
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0.0, vmax=1.0)
    ax.set_xticks(range(len(xs)), ["%.3f" % x for x in xs])
    ax.set_yticks(range(len(ys)), ["%.3f" % y for y in ys])
    ax.set_xlabel("x (m, table grid frame, robot's left)")
    ax.set_ylabel("y (m, away from the robot)")
    ax.set_title(title or "grasp success by position")
    fig.colorbar(im, ax=ax, label="success rate")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------- store
def _json_safe(o):
    """NaN/inf -> None recursively (results.json is strict JSON)."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    return o


class ResultStore:
    """The output folder of one run: finished trials in trials.jsonl (appended as they finish,
    so an interrupted run keeps them), results.json, summary.md and the heat map rewritten after
    each. Reopening the same folder with the same scenario resumes: `pending()` leaves out the
    trials already finished (matched by index and definition key)."""

    def __init__(self, out_dir: str, scenario: Scenario, retry_aborted: bool = False,
                 logger=None):
        self.out_dir, self.scenario = out_dir, scenario
        self.log = logger or (lambda msg: None)
        os.makedirs(os.path.join(out_dir, "trials"), exist_ok=True)
        self.results: Dict[int, dict] = {}
        self.run_info: dict = {}
        by_index = {t.index: t for t in scenario.trials}
        path = os.path.join(out_dir, TRIALS_JSONL)
        stale = 0
        if os.path.exists(path):
            with open(path) as f:
                for line in f:
                    line = line.strip()
                    if not line:
                        continue
                    try:
                        r = json.loads(line)
                    except ValueError:             # a line cut short by a kill: redo that trial
                        stale += 1
                        continue
                    t = by_index.get(r.get("index"))
                    if t is None or r.get("key") != t.key():
                        stale += 1
                    elif retry_aborted and r.get("aborted_by_benchmark"):
                        continue
                    else:
                        self.results[t.index] = r
            if stale:
                self.log("%s: %d finished trial(s) do not match this scenario; they are "
                         "run again" % (path, stale))
            self._rewrite_jsonl()
        with open(os.path.join(out_dir, SCENARIO_COPY), "w") as f:
            yaml.safe_dump(scenario.source, f, sort_keys=False)

    def previous_runs(self) -> List[dict]:
        """The `runs` list (started, wall_time_s, workers, ...) of the results.json in the folder,
        so the wall time of a resumed run adds up; [] when there is none."""
        try:
            with open(os.path.join(self.out_dir, RESULTS_FILE)) as f:
                runs = json.load(f)["summary"].get("runs", [])
            return [r for r in runs if isinstance(r, dict) and "wall_time_s" in r]
        except (OSError, ValueError, KeyError, TypeError):
            return []

    def pending(self) -> List[Trial]:
        return [t for t in self.scenario.trials if t.index not in self.results]

    def _rewrite_jsonl(self):
        path = os.path.join(self.out_dir, TRIALS_JSONL)
        with open(path + ".tmp", "w") as f:
            for i in sorted(self.results):
                f.write(json.dumps(_json_safe(self.results[i])) + "\n")
        os.replace(path + ".tmp", path)

    def record(self, result: dict, write_outputs: bool = True):
        """Keep one finished trial (appended to trials.jsonl at once), then rewrite outputs."""
        self.results[result["index"]] = result
        with open(os.path.join(self.out_dir, TRIALS_JSONL), "a") as f:
            f.write(json.dumps(_json_safe(result)) + "\n")
            f.flush()
            os.fsync(f.fileno())
        if write_outputs:
            self.write_outputs()

    def ordered(self) -> List[dict]:
        return [self.results[i] for i in sorted(self.results)]

    def write_outputs(self, run_info: Optional[dict] = None) -> dict:
        """Rewrite results.json, summary.md and the heat map from the trials finished so far."""
        if run_info is not None:
            self.run_info = dict(run_info)
        results = self.ordered()
        summary = summarize(results)
        summary.update(self.run_info)
        doc = {"scenario": self.scenario.name, "description": self.scenario.description,
               "seed": self.scenario.seed, "n_planned": len(self.scenario.trials),
               "complete": len(results) == len(self.scenario.trials),
               "trials": results, "summary": summary}
        path = os.path.join(self.out_dir, RESULTS_FILE)
        with open(path + ".tmp", "w") as f:
            json.dump(_json_safe(doc), f, indent=1)
        os.replace(path + ".tmp", path)
        if results:
            with open(os.path.join(self.out_dir, SUMMARY_MD), "w") as f:
                f.write(summary_markdown(self.scenario.name, summary, self.run_info))
            write_heatmap(summary, os.path.join(self.out_dir, HEATMAP_PNG),
                          "%s: success by position (%d trials)" % (self.scenario.name,
                                                                    len(results)))
        return doc


def write_ground_truth_csv(path: str, samples: Sequence[Sequence[float]]):
    """Ground-truth samples of the target: sim_time (s), x, y, z (bottom centre, m, base_link),
    centre_z (m), distance from the true hand point (hand_tool) to the object's centre (m)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["sim_time_s", "x_m", "y_m", "z_m", "centre_z_m", "hand_to_centre_m"])
        for row in samples:
            w.writerow(["%.4f" % row[0]] + ["%.5f" % v for v in row[1:]])
