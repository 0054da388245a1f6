"""Parameters of the planning nodes: config/planning.yaml's sections -> validated dataclasses,
filled by vs_grasping.params.fill_dataclass (unknown or mistyped keys are refused by their full
name). ROS-free; the nodes read them with nodes.ros_io.read_params.

  PregraspPlannerParams  pregrasp_planner's private namespace: the collision, pregrasp, planner,
                         execution and standing_pose sections plus the launch file's
                         octomap_service, aim_head, camera_frame
  PlanningParams         the whole file (load_params / load_yaml), octomap section included: the
                         octomap section is octomap_builder's (mapping.octomap_core.OctomapConfig
                         plus the node's own keys, OctomapSection)
Each section dataclass validates its ranges; sections that mix two users' keys (pregrasp: the
selector's PregraspConfig plus the pipeline's half_depth / exclusion_radius) subclass the
selector's config and add the rest.
"""
from dataclasses import dataclass, field
from typing import Dict

from vs_grasping.mapping.octomap_core import OctomapConfig
from vs_grasping.params import fill_dataclass
from vs_grasping.planning.collision import CollisionConfig
from vs_grasping.planning.motion_planner import PlannerConfig
from vs_grasping.planning.object_shape import ObjectShapeConfig
from vs_grasping.planning.pregrasp import PregraspConfig
from vs_grasping.planning.standing_pose import StandingPoseParams
from vs_grasping.robot.names import CAMERA_OPTICAL_FRAME


def check_frame_name(key, frame):
    """A tf frame name parameter: non-empty, no leading '/' (tf2 refuses one), no whitespace;
    raises ValueError naming the key."""
    if not isinstance(frame, str) or not frame or frame.startswith("/") or \
            any(c.isspace() for c in frame):
        raise ValueError("%s = %r: must be a tf frame name (non-empty, no leading '/', no "
                         "spaces)" % (key, frame))
    return frame


@dataclass
class OctomapSection(OctomapConfig):
    """The octomap section: the map's OctomapConfig plus octomap_builder's own settings."""
    frame_id: str = "base_link"
    integrate_every: int = 1
    marker_rate: float = 1.0
    tf_timeout: float = 0.2
    save_path: str = "/tmp/vs_grasping_scene.bt"

    def validate(self):
        super().validate()
        if self.integrate_every < 1:
            raise ValueError("octomap/integrate_every must be >= 1")
        if not 0.0 <= self.marker_rate <= 30.0:
            raise ValueError("octomap/marker_rate must be in [0, 30] Hz")
        if not 0.0 <= self.tf_timeout <= 5.0:
            raise ValueError("octomap/tf_timeout must be in [0, 5] s")
        return self


@dataclass
class PregraspSection(PregraspConfig):
    """The pregrasp section: PregraspSelector's settings plus the pipeline's map crop, support
    surface service and object shape measurement."""
    half_depth: Dict[str, float] = field(default_factory=lambda: {"default": 0.035})
    exclusion_radius: float = 0.13      # m, map sphere around the target ignored for planning
                                        # when its shape was not measured
    exclusion_margin: float = 0.03      # m, else: the measured body and handle grown by this
    surface_service: str = "octomap_builder/get_support_surface"   # "" = none: the prior
    surface_timeout: float = 2.0        # s, wait for that service
    measure_shape: bool = True          # measure the object's radius, top and handle in the map
    object_shape: ObjectShapeConfig = field(default_factory=ObjectShapeConfig)

    def validate(self):
        super().validate()
        self.object_shape.validate()
        if not 0.0 <= self.surface_timeout <= 30.0:
            raise ValueError("pregrasp/surface_timeout must be in [0, 30] s")
        if not 0.0 < self.exclusion_radius <= 0.5:
            raise ValueError("pregrasp/exclusion_radius must be in (0, 0.5] m")
        if not 0.0 <= self.exclusion_margin <= 0.2:
            raise ValueError("pregrasp/exclusion_margin must be in [0, 0.2] m")
        for k, v in self.half_depth.items():
            if not 0.0 < float(v) <= 0.2:
                raise ValueError("pregrasp/half_depth/%s must be in (0, 0.2] m" % k)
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
class PlannerSections:
    """The sections pregrasp planning reads (config/planning.yaml)."""
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    pregrasp: PregraspSection = field(default_factory=PregraspSection)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    execution: ExecutionParams = field(default_factory=ExecutionParams)
    standing_pose: StandingPoseParams = field(default_factory=StandingPoseParams)   # issue 19

    @property
    def half_depth(self):
        return self.pregrasp.half_depth

    @property
    def exclusion_radius(self):
        return self.pregrasp.exclusion_radius

    def half_depth_for(self, object_class):
        return float(self.half_depth.get(object_class, self.half_depth.get("default", 0.035)))


@dataclass
class PregraspPlannerParams(PlannerSections):
    """pregrasp_planner's private parameters (its namespace also holds the octomap section,
    which is octomap_builder's: the node's reader excludes it)."""
    octomap_service: str = "octomap_builder/get"   # map service the planner fetches from
    aim_head: bool = True               # turn the head to the checked pan before the arm moves
    camera_frame: str = CAMERA_OPTICAL_FRAME   # the head camera's optical frame (URDF link):
                                        # the tag visibility check's camera

    def validate(self):
        check_frame_name("camera_frame", self.camera_frame)
        return self


@dataclass
class PlanningParams(PlannerSections):
    """The whole of config/planning.yaml."""
    octomap: OctomapSection = field(default_factory=OctomapSection)

    @property
    def octomap_node(self):
        """octomap_builder's own keys of the octomap section (the same object)."""
        return self.octomap


def load_params(d, section=""):
    """PlanningParams from a nested dict shaped like config/planning.yaml; raises ValueError
    naming the bad key (section: the prefix of those names, e.g. the node's namespace)."""
    return fill_dataclass(PlanningParams, dict(d or {}), section)


def load_yaml(path):
    import yaml
    with open(path) as f:
        return load_params(yaml.safe_load(f))
