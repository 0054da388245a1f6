"""Parameters of the mapping and planning nodes: one nested dict (config/planning.yaml, or the
node's private ROS parameters) -> validated dataclasses. ROS-free; nodes pass rospy's dict."""
from dataclasses import dataclass, field, fields
from typing import Dict

from vs_grasping.mapping.octomap_core import OctomapConfig
from vs_grasping.planning.collision import CollisionConfig
from vs_grasping.planning.motion_planner import PlannerConfig
from vs_grasping.planning.pregrasp import PregraspConfig


@dataclass
class OctomapNodeParams:
    """octomap_builder settings beyond OctomapConfig (see config/planning.yaml)."""
    frame_id: str = "base_link"
    integrate_every: int = 1
    marker_rate: float = 1.0
    tf_timeout: float = 0.2
    save_path: str = "/tmp/vs_grasping_scene.bt"

    def validate(self):
        if self.integrate_every < 1:
            raise ValueError("octomap/integrate_every must be >= 1")
        if not 0.0 <= self.marker_rate <= 30.0:
            raise ValueError("octomap/marker_rate must be in [0, 30] Hz")
        if not 0.0 <= self.tf_timeout <= 5.0:
            raise ValueError("octomap/tf_timeout must be in [0, 5] s")
        return self


@dataclass
class ExecutionParams:
    goal_tolerance: float = 0.0175
    arrival_tolerance: float = 0.03
    ready_seed: bool = True
    approach_retract: float = 0.06     # m: plan to this far behind the pregrasp, then straight in

    def validate(self):
        if not 0.0 < self.goal_tolerance <= 0.2 or not 0.0 < self.arrival_tolerance <= 0.3:
            raise ValueError("execution tolerances must be in (0, 0.2] / (0, 0.3] rad")
        if not 0.0 <= self.approach_retract <= 0.2:
            raise ValueError("execution/approach_retract must be in [0, 0.2] m")
        return self


@dataclass
class PlanningParams:
    octomap: OctomapConfig = field(default_factory=OctomapConfig)
    octomap_node: OctomapNodeParams = field(default_factory=OctomapNodeParams)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    pregrasp: PregraspConfig = field(default_factory=PregraspConfig)
    half_depth: Dict[str, float] = field(default_factory=lambda: {"default": 0.035})
    exclusion_radius: float = 0.13
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    execution: ExecutionParams = field(default_factory=ExecutionParams)

    def half_depth_for(self, object_class):
        return float(self.half_depth.get(object_class, self.half_depth.get("default", 0.035)))


def _fill(cls, values, section):
    names = {f.name for f in fields(cls)}
    unknown = set(values) - names
    if unknown:
        raise ValueError("unknown parameter(s) in '%s': %s" % (section, ", ".join(sorted(unknown))))
    obj = cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items()})
    return obj.validate()


def load_params(d):
    """PlanningParams from a nested dict shaped like config/planning.yaml; raises ValueError
    naming the bad key."""
    d = dict(d or {})
    octo = dict(d.get("octomap", {}))
    node_keys = {f.name for f in fields(OctomapNodeParams)}
    node = {k: octo.pop(k) for k in list(octo) if k in node_keys}
    pre = dict(d.get("pregrasp", {}))
    half_depth = pre.pop("half_depth", {"default": 0.035})
    exclusion = float(pre.pop("exclusion_radius", 0.13))
    if not 0.0 < exclusion <= 0.5:
        raise ValueError("pregrasp/exclusion_radius must be in (0, 0.5] m")
    for k, v in half_depth.items():
        if not 0.0 < float(v) <= 0.2:
            raise ValueError("pregrasp/half_depth/%s must be in (0, 0.2] m" % k)
    extra = set(d) - {"octomap", "collision", "pregrasp", "planner", "execution"}
    if extra:
        raise ValueError("unknown parameter section(s): %s" % ", ".join(sorted(extra)))
    return PlanningParams(
        octomap=_fill(OctomapConfig, octo, "octomap"),
        octomap_node=_fill(OctomapNodeParams, node, "octomap"),
        collision=_fill(CollisionConfig, dict(d.get("collision", {})), "collision"),
        pregrasp=_fill(PregraspConfig, pre, "pregrasp"),
        half_depth={k: float(v) for k, v in half_depth.items()},
        exclusion_radius=exclusion,
        planner=_fill(PlannerConfig, dict(d.get("planner", {})), "planner"),
        execution=_fill(ExecutionParams, dict(d.get("execution", {})), "execution"))


def load_yaml(path):
    import yaml
    with open(path) as f:
        return load_params(yaml.safe_load(f))
