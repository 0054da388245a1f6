"""One grasp trial of the benchmark, fully resolved: what a worker runs and a result records.

`scenario.parse_scenario` expands a scenario YAML into these; the runner sends them to the
workers as dicts (`Trial.to_dict` / `Trial.from_dict`, JSON-safe).
"""
import hashlib
import json
from dataclasses import asdict, dataclass
from typing import List, Tuple


@dataclass(frozen=True)
class StackConfig:
    """What a launched grasp stack is configured with; trials with equal configs share a stack."""
    arm_mount_error: Tuple[float, ...] = (0.0,) * 6     # m, m, m, rad, rad, rad
    camera_mount_error: Tuple[float, ...] = (0.0,) * 6
    visual_feedback: bool = True
    target_tracking: bool = False
    stopping_distance: float = 0.005                    # m
    servo_gain: str = ""                                # "" = default, else 1/s as text
    calibrate: bool = False     # the worker runs calibrate_arm_mount first, then relaunches
                                # the stack with its correction (launch_args leaves it out)
    online_correction: bool = True   # the grasp pipeline's online arm correction (visual
                                     # servoing only); false to measure without it
    base_motion: bool = True         # the grasp pipeline may move the mobile base to a better
                                     # standing pose (issue 19); false: the base stays put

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
        if not self.online_correction:
            args.append("online_correction:=false")
        args.append("base_motion:=%s" % str(self.base_motion).lower())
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
    object: str                                 # the target: its class's object nearest the robot
    class_name: str
    position: Tuple[float, float]               # m, table grid frame (after jitter / draw)
    yaw: float                                  # rad
    distractors: Tuple[Placement, ...]
    stack: StackConfig
    success_lift: float                         # m
    settle_time: float                          # s, sim
    trial_timeout: float                        # s, wall
    table_height: float = 0.74                  # m, table top (the simulator rebuilds it)
    table_size: Tuple[float, float] = (1.20, 0.80)   # m, [width (base y), depth (base x)]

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
        if "table_size" in d:
            d["table_size"] = tuple(d["table_size"])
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
        if not d["stack"]["calibrate"]:
            d["stack"].pop("calibrate")      # keys of results from before the field stay valid
        if d["stack"]["online_correction"]:
            d["stack"].pop("online_correction")   # the same, for the default
        if d["stack"]["base_motion"]:
            d["stack"].pop("base_motion")         # the same
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
