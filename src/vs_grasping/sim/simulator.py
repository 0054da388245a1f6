"""PyBullet simulation of the MBot-like robot with its Kinova j2s6s300 arm, head camera and table.

`Simulator` owns its PyBullet client (DIRECT by default, GUI on request) and addresses bodies by
name. The robot is the TRUE model: calibration errors exist only in what the control stack believes.

Frames: every pose in and out of this class is in the WORLD frame (m), the table's fixed frame,
unless a name says otherwise. world = odom = the robot's base_link (= base_footprint) at its
start pose, so while the base has not moved world poses are base_link poses, as they were when
the base was bolted down. The mobile base (`sim.base`: holonomic, limited, a 0.5 s command
timeout) moves the robot body kinematically every physics step (`command_base`, `base_pose`,
`world_T_base`, `link_pose_in_base`); a step that would bring the base's body (base_link, head,
camera; not the arm) within `config.base_collision_margin` of the table, an object or a box is
undone and the base stopped (`base_status` counts these). `reset` brings the base home.

Control, as on the real robot: arm joint velocities (rad/s, expire after `velocity_timeout` s like
the Kinova driver's watchdog), joint trajectories, finger positions (0 open .. 100 closed, force
limited), head pan (rad). Grasping is contact physics only: nothing attaches an object to the hand.
Static boxes (obstacles for tests) are added by name with `spawn_box`. A contact record keeps,
since its last clear, which robot link touched which named body (`contact_record`).
No rospy here; the `pybullet_bridge` node is a thin adapter over this class.
"""
import contextlib
import logging
import math
import os
import pkgutil
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from typing import Dict, Optional, Sequence

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from vs_grasping.robot.geometry import matrix_to_position_quaternion
from vs_grasping.robot.fingers import (FINGER_MAX_CLOSURE, FINGER_TIP_RATIO, angle_to_closure,
                                       closure_to_angles)
from vs_grasping.robot.names import (ARM_JOINTS, FINGER_JOINTS, FINGER_TIP_JOINTS, HEAD_JOINT,
                                     WRIST_TAG_LINKS)
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.sim.camera import depth_from_zbuffer, opengl_projection, opengl_view
from vs_grasping.sim.objects import OBJECTS, TableSpec
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.tag_textures import write_tag_textures
from vs_grasping.robot.trajectory import JointTrajectory
from vs_grasping.sim.base import BaseLimits, BaseState, HolonomicBase



@dataclass
class SimConfig:
    """Simulator settings (SI units). Validated by `validate()`."""
    gui: bool = False
    time_step: float = 1.0 / 240.0          # s, physics step
    renderer: str = "auto"                  # "auto" (EGL if it loads, else tiny), "egl", "tiny"
    camera: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    velocity_timeout: float = 0.1           # s, joint velocity command watchdog (Kinova driver)
    finger_max_closure: float = FINGER_MAX_CLOSURE   # rad, proximal finger joint at command 100
    finger_speed: float = 1.0               # rad/s
    finger_force: float = 1.5               # N m, proximal joint torque limit of fingers 2 and 3
    thumb_force_ratio: float = 2.0          # finger 1 (the thumb) opposes two fingers: twice the torque
    finger_tip_ratio: float = FINGER_TIP_RATIO       # tip joint target / the proximal angle
    head_speed: float = 1.5                 # rad/s
    arm_force_scale: float = 1.0            # x URDF effort limits
    table: TableSpec = field(default_factory=TableSpec)   # the table at start (set_table changes it)
    depth_noise: bool = False               # add structured-light depth noise (sigma grows with z^2)
    contact_every: int = 1                  # physics steps between contact-record samples (0 = off)
    touch_distance: float = 0.0             # m, a contact point this close (or penetrating) counts
    seed: int = 0
    start_time: float = 0.0                 # s, sim time at start (a restarted simulator resumes
                                            # its predecessor's clock: ROS time never runs back)
    base: BaseLimits = field(default_factory=BaseLimits)   # the mobile base's limits
    base_collision_margin: float = 0.01     # m: a base step ending closer than this to the table,
                                            # an object or a box (and closer than before) is undone

    def validate(self):
        if not 0.0 < self.time_step <= 0.02:
            raise ValueError("time_step must be in (0, 0.02] s, got %r" % self.time_step)
        if self.renderer not in ("auto", "egl", "tiny"):
            raise ValueError("renderer must be auto, egl or tiny, got %r" % self.renderer)
        if self.velocity_timeout <= 0.0:
            raise ValueError("velocity_timeout must be > 0 s")
        if not 0.0 < self.finger_max_closure <= FINGER_MAX_CLOSURE:
            raise ValueError("finger_max_closure must be in (0, %g] rad" % FINGER_MAX_CLOSURE)
        self.table.validate()
        if self.contact_every < 0:
            raise ValueError("contact_every must be >= 0 steps (0 = no contact record)")
        if not -0.01 <= self.touch_distance <= 0.01:
            raise ValueError("touch_distance must be in [-0.01, 0.01] m")
        if not (math.isfinite(self.start_time) and self.start_time >= 0.0):
            raise ValueError("start_time must be a finite time >= 0 s, got %r" % self.start_time)
        self.base.validate()
        if not 0.0 <= self.base_collision_margin <= 0.1:
            raise ValueError("base_collision_margin must be in [0, 0.1] m")
        return self

    @property
    def grid_origin(self):
        """World xy (m; = base_link at the start pose) of the table grid frame's origin:
        TableSpec.grid_origin (0.14 m behind the table's near edge, on its centre line;
        (0.50, -0.10) for the default table)."""
        return self.table.grid_origin


@dataclass
class Contact:
    """One entry of the contact record: robot link `link` touched named body `body`.
    max_force: largest normal force seen (N); first_time / last_time: sim time of the first and
    last sample in contact (s); samples: steps sampled in contact; min_distance: deepest contact
    distance (m, negative = penetration)."""
    link: str
    body: str
    max_force: float
    first_time: float
    last_time: float
    samples: int
    min_distance: float


@dataclass
class BaseStatus:
    """The mobile base: pose (x, y, yaw; m, rad, world = odom), twist (vx, vy, wz; m/s, rad/s,
    base frame), moving; collisions: base steps refused since the start (or the last reset)
    because the base's body would have come within the margin of `last_collision_body` (with
    its link `last_collision_link`, at sim time `last_collision_time` s, -1 = none)."""
    pose: tuple
    twist: tuple
    moving: bool
    collisions: int
    last_collision_body: str
    last_collision_link: str
    last_collision_time: float


# The robot's own body that the base carries and that must not hit the table: the base and
# mast (base_link's shapes), the head and the camera; the arm is the grasp stack's business.
BASE_BODY_LINKS = ("base_link", "head_pan_link", "camera_link")


@dataclass
class JointState:
    names: Sequence[str]
    position: np.ndarray      # rad
    velocity: np.ndarray      # rad/s
    effort: np.ndarray        # N m


def pose_matrix(position, quaternion_xyzw):
    m = np.eye(4)
    m[:3, :3] = np.array(pybullet.getMatrixFromQuaternion(quaternion_xyzw)).reshape(3, 3)
    m[:3, 3] = position
    return m


def _matrix_to_quaternion(r):
    """Unit quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    m = np.eye(4)
    m[:3, :3] = r
    return [float(v) for v in matrix_to_position_quaternion(m)[1]]


@contextlib.contextmanager
def _c_stdout_to_stderr():
    """PyBullet's C++ code prints warnings on stdout; keep stdout clean for JSON and pipes."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _load_egl(client):
    """Load PyBullet's EGL renderer plugin (hardware path, Mesa's llvmpipe on a CPU); -1 if absent."""
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return -1
    return client.loadPlugin(loader.get_filename(), "_eglRendererPlugin")


class Simulator:
    """The simulated robot, table and objects; one PyBullet client per instance."""

    def __init__(self, config: Optional[SimConfig] = None, urdf_xml: Optional[str] = None,
                 logger: Optional[logging.Logger] = None):
        self.config = (config or SimConfig()).validate()
        self.log = logger or logging.getLogger("vs_grasping.sim")
        self._rng = np.random.default_rng(self.config.seed)
        self._tmpdir = tempfile.TemporaryDirectory(prefix="vs_grasping_sim_")
        mode = pybullet.GUI if self.config.gui else pybullet.DIRECT
        with _c_stdout_to_stderr():
            self.client = bullet_client.BulletClient(connection_mode=mode)
            self._egl_plugin = -1
            if not self.config.gui and self.config.renderer in ("auto", "egl"):
                self._egl_plugin = _load_egl(self.client)
        if self._egl_plugin < 0 and self.config.renderer == "egl":
            raise RuntimeError("renderer 'egl' requested but PyBullet's EGL plugin did not load")
        self._renderer = (pybullet.ER_BULLET_HARDWARE_OPENGL
                          if self._egl_plugin >= 0 or self.config.gui else pybullet.ER_TINY_RENDERER)
        self.client.setTimeStep(self.config.time_step)
        self.client.setGravity(0, 0, -9.81)
        self.client.setPhysicsEngineParameter(numSolverIterations=80)
        self.bodies: Dict[str, int] = {}
        self._object_ids: Dict[str, str] = {}     # body name -> catalogue id
        self._boxes: Dict[str, np.ndarray] = {}   # body name -> half extents (m)
        self._contacts: Dict[tuple, Contact] = {}  # (link, body) -> record since the last clear
        self._body_names: Dict[int, str] = {}     # PyBullet id -> name (rebuilt when bodies change)
        self._steps = 0
        self.time = float(self.config.start_time)
        self._resting = load_named_poses()["resting"]
        self.base = HolonomicBase(self.config.base)
        self.base_teleports = 0     # resets and restores so far: a base goal in progress is void
        self._base_collisions = 0
        self._last_base_collision = ("", "", -math.inf)
        self._build_world(urdf_xml)
        self.reset()

    # ------------------------------------------------------------------ construction
    def _build_world(self, urdf_xml):
        c = self.client
        if urdf_xml is None:
            from vs_grasping.robot.model import load_robot_urdf
            urdf_xml = load_robot_urdf()
        from vs_grasping import PACKAGE_ROOT
        urdf_xml = self._with_own_tag_meshes(urdf_xml.replace("package://vs_grasping/",
                                                              PACKAGE_ROOT + "/"))
        urdf_path = os.path.join(self._tmpdir.name, "robot.urdf")
        with open(urdf_path, "w") as f:
            f.write(urdf_xml)
        plane = c.createCollisionShape(pybullet.GEOM_PLANE)
        floor_vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=[5, 5, 0.001],
                                        rgbaColor=[0.75, 0.75, 0.72, 1])
        self.bodies["floor"] = c.createMultiBody(0, plane, floor_vis, [0, 0, 0])
        with _c_stdout_to_stderr():
            self.robot = c.loadURDF(urdf_path, [0, 0, 0], useFixedBase=True,
                                    flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        self.bodies["robot"] = self.robot
        self.joint_index, self.link_index = {}, {}
        self._link_names = {-1: c.getBodyInfo(self.robot)[0].decode()}   # link index -> name
        self._lower, self._upper, self._max_velocity, self._max_force = {}, {}, {}, {}
        for j in range(c.getNumJoints(self.robot)):
            info = c.getJointInfo(self.robot, j)
            name, link = info[1].decode(), info[12].decode()
            self.joint_index[name] = j
            self.link_index[link] = j
            self._link_names[j] = link
            self._lower[name], self._upper[name] = info[8], info[9]
            self._max_force[name], self._max_velocity[name] = info[10], info[11]
        missing = [n for n in ARM_JOINTS + FINGER_JOINTS + FINGER_TIP_JOINTS + (HEAD_JOINT,)
                   if n not in self.joint_index]
        if missing:
            raise ValueError("robot URDF lacks joints %s" % missing)
        self.arm_idx = [self.joint_index[n] for n in ARM_JOINTS]
        self.finger_idx = [self.joint_index[n] for n in FINGER_JOINTS]
        self.tip_idx = [self.joint_index[n] for n in FINGER_TIP_JOINTS]
        self.head_idx = self.joint_index[HEAD_JOINT]
        self.arm_max_velocity = np.array([self._max_velocity[n] for n in ARM_JOINTS])
        self.camera_link = self.link_index["camera_rgb_optical_frame"]
        self._base_body_links = [-1 if n == self._link_names[-1] else self.link_index[n]
                                 for n in BASE_BODY_LINKS]
        self.hand_tool_link = self.link_index["hand_tool"]
        # Rigid bodies everywhere; friction so that the finger pads can hold objects.
        for link in range(-1, c.getNumJoints(self.robot)):
            c.changeDynamics(self.robot, link, lateralFriction=1.0, spinningFriction=0.002,
                             rollingFriction=0.0001)
        for j in self.finger_idx:
            c.changeDynamics(self.robot, j, maxJointVelocity=self.config.finger_speed)
        self._apply_tag_textures()
        self._build_table()

    def _with_own_tag_meshes(self, urdf_xml):
        """Give every tag plate its own copy of the quad mesh: PyBullet shares one graphics shape
        between links that load the same file, and a texture set on one then shows up on another."""
        root = ET.fromstring(urdf_xml)
        for link in root.iter("link"):
            if link.get("name") in WRIST_TAG_LINKS:
                for mesh in (m for visual in link.findall("visual") for m in visual.iter("mesh")):
                    copy = os.path.join(self._tmpdir.name, link.get("name") + ".obj")
                    shutil.copyfile(mesh.get("filename"), copy)
                    mesh.set("filename", copy)
        return ET.tostring(root, encoding="unicode")

    def _apply_tag_textures(self):
        paths = write_tag_textures(os.path.join(self._tmpdir.name, "tags"))
        for tag_id, link_name in enumerate(WRIST_TAG_LINKS):
            texture = self.client.loadTexture(paths[tag_id])
            self.client.changeVisualShape(self.robot, self.link_index[link_name],
                                          textureUniqueId=texture, rgbaColor=[1, 1, 1, 1])

    def _build_table(self):
        c, t = self.client, self.config.table
        half = [t.depth / 2, t.width / 2, t.thickness / 2]
        centre = [t.near_edge_x + t.depth / 2, t.centre_y, t.height - t.thickness / 2]
        top_col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        top_vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=t.rgba)
        leg_half = [0.025, 0.025, (t.height - t.thickness) / 2]
        leg_col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=leg_half)
        leg_vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=leg_half,
                                      rgbaColor=[0.35, 0.25, 0.18, 1])
        legs = [[sx * (t.depth / 2 - 0.05), sy * (t.width / 2 - 0.05), -t.height / 2]
                for sx in (-1, 1) for sy in (-1, 1)]
        self.bodies["table"] = c.createMultiBody(
            0, top_col, top_vis, centre,
            linkMasses=[0] * 4, linkCollisionShapeIndices=[leg_col] * 4,
            linkVisualShapeIndices=[leg_vis] * 4, linkPositions=legs,
            linkOrientations=[[0, 0, 0, 1]] * 4, linkInertialFramePositions=[[0, 0, 0]] * 4,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4, linkParentIndices=[0] * 4,
            linkJointTypes=[pybullet.JOINT_FIXED] * 4, linkJointAxis=[[0, 0, 1]] * 4)
        c.changeDynamics(self.bodies["table"], -1, lateralFriction=0.6)

    def set_table(self, height: Optional[float] = None, width: Optional[float] = None,
                  depth: Optional[float] = None) -> TableSpec:
        """Rebuild the table with a new top height / width / depth (m; None keeps each), same
        near edge and centre line (the grid frame's xy stays, its z is the new top). Only with
        no object or box on the table (remove them first: they would float or be buried);
        ValueError naming the field outside TableSpec's ranges, or with objects present.
        Returns the new TableSpec (also `config.table`); nothing is rebuilt when equal."""
        old = self.config.table
        new = replace(old, height=old.height if height is None else float(height),
                      width=old.width if width is None else float(width),
                      depth=old.depth if depth is None else float(depth)).validate()
        if new == old:
            return old
        if self._object_ids or self._boxes:
            raise ValueError("the table can change only with no objects on it (%s present): "
                             "reset with remove_objects first"
                             % ", ".join(list(self._object_ids) + list(self._boxes)))
        self.client.removeBody(self.bodies.pop("table"))
        self.config.table = new
        self._build_table()
        self._body_names = {}
        self.log.info("table rebuilt: top %.3f m, %.2f x %.2f m (width x depth)",
                      new.height, new.width, new.depth)
        return new

    def set_table_color(self, rgba):
        """Change the table top's colour (for rendering variety)."""
        self.client.changeVisualShape(self.bodies["table"], -1, rgbaColor=list(rgba))

    # ------------------------------------------------------------------ objects
    def grid_to_base(self, x, y):
        """Table grid frame (x to the robot's left, y away from it; m) -> world xy (m): the
        base_link xy at the start pose (the name is from the bolted-down base); the grid is
        the table's and does not move with the base."""
        gx, gy = self.config.table.grid_origin
        return gx + y, gy + x

    def spawn_object(self, object_id: str, x: float, y: float, yaw: float = 0.0,
                     name: Optional[str] = None) -> str:
        """Place catalogue object `object_id` upright on the table at grid position (x, y) m with
        yaw rad; returns its body name. Raises KeyError for an unknown id, ValueError when the
        position is off the table or the name is taken."""
        if object_id not in OBJECTS:
            raise KeyError("unknown object '%s' (known: %s)" % (object_id, ", ".join(OBJECTS)))
        name = name or object_id
        if name in self.bodies:
            raise ValueError("a body named '%s' exists already" % name)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError("object pose must be finite")
        spec, t = OBJECTS[object_id], self.config.table
        bx, by = self.grid_to_base(x, y)
        margin = spec.width / 2 + 0.01
        if not (t.near_edge_x + margin <= bx <= t.near_edge_x + t.depth - margin
                and abs(by - t.centre_y) <= t.width / 2 - margin):
            raise ValueError("position (%.3f, %.3f) m is off the table" % (x, y))
        c = self.client
        kinds = {"cylinder": pybullet.GEOM_CYLINDER, "box": pybullet.GEOM_BOX,
                 "sphere": pybullet.GEOM_SPHERE}
        vis_kw = dict(shapeTypes=[], radii=[], halfExtents=[], lengths=[], rgbaColors=[],
                      visualFramePositions=[])
        col_kw = dict(shapeTypes=[], radii=[], halfExtents=[], lengths=[], collisionFramePositions=[])
        for part in spec.parts:
            r = part.size[0] if part.shape != "box" else 0.0
            half = [s / 2 for s in part.size] if part.shape == "box" else [0, 0, 0]
            length = part.size[1] if part.shape == "cylinder" else 0.0
            for kw, pos_key in ((vis_kw, "visualFramePositions"),) + (
                    ((col_kw, "collisionFramePositions"),) if part.collides else ()):
                kw["shapeTypes"].append(kinds[part.shape])
                kw["radii"].append(r)
                kw["halfExtents"].append(half)
                kw["lengths"].append(length)
                kw[pos_key].append(list(part.position))
            vis_kw["rgbaColors"].append(list(part.rgba))
        vis = c.createVisualShapeArray(**vis_kw)
        col = c.createCollisionShapeArray(**col_kw)
        com = [0, 0, spec.height / 2]
        body = c.createMultiBody(spec.mass, col, vis, [bx, by, t.height + 0.0005],
                                 c.getQuaternionFromEuler([0, 0, yaw]),
                                 baseInertialFramePosition=com)
        c.changeDynamics(body, -1, lateralFriction=spec.lateral_friction, spinningFriction=0.002,
                         rollingFriction=0.0005 if object_id == "orange" else 0.0001)
        self.bodies[name] = body
        self._object_ids[name] = object_id
        self._body_names = {}
        return name

    def spawn_box(self, name: str, half_extents: Sequence[float], pose: np.ndarray,
                  rgba: Sequence[float] = (0.2, 0.6, 0.2, 1.0)) -> str:
        """Add a static (fixed, mass 0) box named `name`: half edges `half_extents` (3 values, m),
        centre and orientation `pose` (4x4, world; rotation part orthonormal), colour `rgba`
        (4 values in [0, 1]). Collides with the robot and objects and shows in the camera.
        Removed by `remove_object(name)` and `reset(remove_objects=True)`; `body_pose(name)` is
        its centre. Raises ValueError for a taken or empty name, non-positive or non-finite
        sizes, a non-rigid pose or a bad colour."""
        if not name:
            raise ValueError("a box needs a name")
        if name in self.bodies:
            raise ValueError("a body named '%s' exists already" % name)
        half = np.asarray(half_extents, dtype=float).reshape(-1)
        if half.shape != (3,) or not np.all(np.isfinite(half)) or np.any(half <= 0) \
                or np.any(half > 5.0):
            raise ValueError("box half extents must be 3 finite values in (0, 5] m, got %s"
                             % (half,))
        m = np.asarray(pose, dtype=float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError("box pose must be a finite 4x4 matrix")
        r = m[:3, :3]
        if np.max(np.abs(r.T @ r - np.eye(3))) > 1e-4 or np.linalg.det(r) < 0:
            raise ValueError("box pose rotation is not a rotation matrix")
        colour = np.asarray(rgba, dtype=float).reshape(-1)
        if colour.shape != (4,) or not np.all((colour >= 0) & (colour <= 1)):
            raise ValueError("rgba must be 4 values in [0, 1]")
        c = self.client
        col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half.tolist())
        vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half.tolist(),
                                  rgbaColor=colour.tolist())
        quat = _matrix_to_quaternion(r)
        body = c.createMultiBody(0, col, vis, m[:3, 3].tolist(), quat)
        c.changeDynamics(body, -1, lateralFriction=0.6)
        self.bodies[name] = body
        self._boxes[name] = half
        self._body_names = {}
        return name

    def remove_object(self, name: str):
        """Remove a spawned object or box by name (KeyError if there is none)."""
        if name in self._boxes:
            self.client.removeBody(self.bodies.pop(name))
            del self._boxes[name]
        elif name in self._object_ids:
            self.client.removeBody(self.bodies.pop(name))
            del self._object_ids[name]
        else:
            raise KeyError("no object named '%s'" % name)
        self._body_names = {}

    def object_names(self):
        """Names of the spawned catalogue objects (boxes excluded: see `box_names`)."""
        return list(self._object_ids)

    def box_names(self):
        """Names of the boxes added with `spawn_box`."""
        return list(self._boxes)

    def object_id(self, name):
        return self._object_ids[name]

    def body_pose(self, name) -> np.ndarray:
        """Ground truth: 4x4 pose of body `name` (its bottom-centre frame for objects) in world
        (the robot's own: its base_link's world pose)."""
        if name not in self.bodies:
            raise KeyError("no body named '%s'" % name)
        pos, orn = self.client.getBasePositionAndOrientation(self.bodies[name])
        m = pose_matrix(pos, orn)
        if name in self._object_ids:   # base frame is the inertial frame: shift to the bottom
            m[:3, 3] -= m[:3, :3] @ np.array([0, 0, OBJECTS[self._object_ids[name]].height / 2])
        return m

    # ------------------------------------------------------------------ state
    def link_pose(self, link_name) -> np.ndarray:
        """Ground truth: 4x4 pose of a robot link frame in world (m); = in base_link while the
        base is at its start pose (see `link_pose_in_base`)."""
        s = self.client.getLinkState(self.robot, self.link_index[link_name],
                                     computeForwardKinematics=True)
        return pose_matrix(s[4], s[5])

    def link_pose_in_base(self, link_name) -> np.ndarray:
        """Ground truth: 4x4 pose of a robot link frame in the true base_link (m), wherever the
        base stands."""
        return np.linalg.inv(self.world_T_base()) @ self.link_pose(link_name)

    def hand_tool_pose(self):
        """Ground truth: the true hand_tool frame in world (4x4, m)."""
        return self.link_pose("hand_tool")

    def camera_pose(self):
        """Ground truth: the true camera_rgb_optical_frame in world (4x4, m)."""
        return self.link_pose("camera_rgb_optical_frame")

    # ------------------------------------------------------------------ mobile base
    def base_pose(self):
        """(x, y, yaw) of base_link (= base_footprint) in world = odom (m, rad)."""
        return tuple(float(v) for v in self.base.state.pose)

    def world_T_base(self) -> np.ndarray:
        """4x4 pose of the true base_link in world."""
        x, y, yaw = self.base.state.pose
        c, s = math.cos(yaw), math.sin(yaw)
        m = np.eye(4)
        m[:2, :2] = [[c, -s], [s, c]]
        m[:2, 3] = (x, y)
        return m

    def command_base(self, vx: float, vy: float, wz: float):
        """Base twist goal (base frame: m/s forward, m/s left, rad/s), limited by
        `config.base`; held for its `cmd_timeout` s (then the base brakes to rest).
        ValueError for a non-finite value."""
        self.base.command(vx, vy, wz, self.time)

    def stop_base(self):
        """Stop the base at once (no ramp) and drop its command."""
        self.base.stop()

    def base_status(self) -> BaseStatus:
        s = self.base.state
        body, link, t = self._last_base_collision
        return BaseStatus(s.pose, s.twist, s.moving, self._base_collisions, body, link,
                          t if math.isfinite(t) else -1.0)

    def _place_base(self, state: BaseState):
        self.client.resetBasePositionAndOrientation(
            self.robot, [state.x, state.y, 0.0],
            self.client.getQuaternionFromEuler([0.0, 0.0, state.yaw]))

    def _base_clearance(self, margin):
        """(distance m, body, robot link) of the closest pair within `margin` m of the robot
        and what the base must not push it into: any robot link (the arm too: carried by the
        base, a wrist in the resting pose hits the table edge) and the table or a box; the
        base's body (BASE_BODY_LINKS) and an object (the hand's contacts with objects are the
        grasp's). (inf, "", "") when none."""
        best = (math.inf, "", "")
        queries = [(name, None) for name in ["table"] + list(self._boxes)]
        queries += [(name, link) for name in self._object_ids for link in self._base_body_links]
        for name, link in queries:
            kw = {} if link is None else {"linkIndexA": link}
            for p in self.client.getClosestPoints(self.robot, self.bodies[name], margin, **kw):
                if p[8] < best[0]:
                    best = (p[8], name, self._link_names.get(p[3], str(p[3])))
        return best

    def _step_base(self, dt):
        """Move the base one physics step (kinematically); undo a step into an obstacle."""
        if not self.base.state.moving and self.base.commanded(self.time) == (0.0, 0.0, 0.0):
            return
        before = self.base.state
        margin = self.config.base_collision_margin
        clearance_before = self._base_clearance(margin)[0]
        after = self.base.step(dt, self.time)
        if after.pose == before.pose:
            return
        self._place_base(after)
        distance, body, link = self._base_clearance(margin)
        # a step that gets closer than the margin is refused; one that moves away from an
        # obstacle already within it (spawned there, say) is not, so the base can get clear
        if distance < margin and distance < clearance_before - 1e-6:
            self.base.state = before
            self._place_base(before)
            self.base.stop()
            if self.time - self._last_base_collision[2] > 1.0:   # not every step of a push
                self.log.warning("base stopped at (%.3f, %.3f, %.3f): its %s would come within "
                                 "%.3f m of %s", before.x, before.y, before.yaw, link, distance,
                                 body)
            self._base_collisions += 1
            self._last_base_collision = (body, link, self.time)
            return

    def joint_state(self) -> JointState:
        names = ARM_JOINTS + FINGER_JOINTS + FINGER_TIP_JOINTS + (HEAD_JOINT,)
        idx = self.arm_idx + self.finger_idx + self.tip_idx + [self.head_idx]
        states = self.client.getJointStates(self.robot, idx)
        return JointState(names, np.array([s[0] for s in states]),
                          np.array([s[1] for s in states]), np.array([s[3] for s in states]))

    def arm_positions(self):
        return np.array([s[0] for s in self.client.getJointStates(self.robot, self.arm_idx)])

    def finger_positions(self):
        """Current finger closure, 0 open .. 100 closed."""
        q = [s[0] for s in self.client.getJointStates(self.robot, self.finger_idx)]
        return angle_to_closure(q, self.config.finger_max_closure)

    def head_pan(self):
        return self.client.getJointState(self.robot, self.head_idx)[0]

    def contacts(self, body_a: str, body_b: Optional[str] = None):
        """Ground truth contact points between two named bodies (or with anything)."""
        a = self.bodies[body_a]
        if body_b is None:
            return self.client.getContactPoints(bodyA=a)
        return self.client.getContactPoints(bodyA=a, bodyB=self.bodies[body_b])

    # ------------------------------------------------------------------ contact record
    def _record_contacts(self):
        """Sample the robot's contact points of the last physics step into the record."""
        points = self.client.getContactPoints(bodyA=self.robot)
        if not points:
            return
        if not self._body_names:
            self._body_names = {v: k for k, v in self.bodies.items()}
        limit = self.config.touch_distance
        for p in points:
            if p[2] == self.robot or p[8] > limit:
                continue
            body = self._body_names.get(p[2])
            if body is None:
                continue
            key = (self._link_names.get(p[3], str(p[3])), body)
            rec = self._contacts.get(key)
            if rec is None:
                self._contacts[key] = Contact(key[0], body, p[9], self.time, self.time, 1, p[8])
            else:
                rec.max_force = max(rec.max_force, p[9])
                rec.min_distance = min(rec.min_distance, p[8])
                if rec.last_time != self.time:
                    rec.samples += 1
                rec.last_time = self.time

    def contact_record(self, bodies: Optional[Sequence[str]] = None, clear: bool = False):
        """Ground truth: list of Contact (robot link, named body) pairs that touched since the
        last clear, sampled every `config.contact_every` physics steps (a contact point with
        distance <= `config.touch_distance` m counts). bodies: only these body names (None or
        empty = every named body). clear: empty the whole record after reading it."""
        wanted = set(bodies) if bodies else None
        out = [c for k, c in sorted(self._contacts.items())
               if wanted is None or c.body in wanted]
        if clear:
            self.clear_contacts()
        return out

    def clear_contacts(self):
        """Empty the contact record."""
        self._contacts = {}

    def save_state(self):
        """Snapshot of physics, controller and base state; restore with `restore_state`."""
        return (self.client.saveState(), self.time, dict(self._ctrl), self.base.state)

    def restore_state(self, snapshot):
        state_id, self.time, ctrl, base = snapshot
        self.client.restoreState(stateId=state_id)
        self._ctrl = dict(ctrl)
        self.base.stop()
        self.base.state = base
        self.base_teleports += 1
        self._place_base(base)

    def reset(self, arm_positions: Optional[Sequence[float]] = None, remove_objects=False):
        """Teleport the base home (its start pose, world = odom origin, at rest; the collision
        count cleared), the arm to `arm_positions` (rad; default: the resting pose), open the
        fingers, centre the head and hold everything still."""
        if remove_objects:
            for name in list(self._object_ids) + list(self._boxes):
                self.remove_object(name)
        if arm_positions is None:
            arm_positions = self._resting
        q = self._check_arm_positions(arm_positions)
        c = self.client
        self.base.reset()
        self.base_teleports += 1
        self._place_base(self.base.state)
        self._base_collisions, self._last_base_collision = 0, ("", "", -math.inf)
        for i, j in enumerate(self.arm_idx):
            c.resetJointState(self.robot, j, q[i], 0.0)
        for j in self.finger_idx + self.tip_idx:
            c.resetJointState(self.robot, j, 0.0, 0.0)
        c.resetJointState(self.robot, self.head_idx, 0.0, 0.0)
        self._ctrl = {"mode": "hold", "hold": q.copy(), "velocity": np.zeros(6),
                      "velocity_expires": 0.0, "trajectory": None, "fingers": np.zeros(3),
                      "head": 0.0}
        self._apply_controls()

    # ------------------------------------------------------------------ commands
    def _check_arm_positions(self, q):
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError("arm positions must be 6 finite values (rad), got %s" % (q,))
        for name, v in zip(ARM_JOINTS, q):
            lo, hi = self._lower[name], self._upper[name]
            if lo < hi and not lo - 1e-6 <= v <= hi + 1e-6:
                raise ValueError("%s target %.3f rad outside its limits [%.3f, %.3f]"
                                 % (name, v, lo, hi))
        return q

    def set_arm_velocity(self, qdot: Sequence[float]):
        """Command arm joint velocities (rad/s, j1..j6) for the next `velocity_timeout` s.
        A vector above the joint speed limits is scaled down as a whole (direction kept).
        Raises ValueError on a wrong count or non-finite values. Cancels a running trajectory."""
        v = np.asarray(qdot, dtype=float).reshape(-1)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ValueError("joint velocity command must be 6 finite values (rad/s), got %s" % (v,))
        ratio = np.max(np.abs(v) / self.arm_max_velocity)
        if ratio > 1.0:
            v = v / ratio
        self._ctrl.update(mode="velocity", velocity=v,
                          velocity_expires=self.time + self.config.velocity_timeout, trajectory=None)

    def follow_trajectory(self, trajectory: JointTrajectory):
        """Start following a joint trajectory of the arm (validated by JointTrajectory, times
        relative to now). Raises ValueError if it would jump from the current position or break
        the joint limits."""
        q_now = self.arm_positions()
        start_error = np.max(np.abs(trajectory.positions[0] - q_now))
        if trajectory.times[0] == 0.0 and start_error > 0.05:
            raise ValueError("trajectory starts %.3f rad away from the current position" % start_error)
        for q in trajectory.positions:
            self._check_arm_positions(q)
        trajectory.check_velocity(self.arm_max_velocity * 1.05)
        if trajectory.times[0] > 0.0:
            trajectory = trajectory.prepend(q_now)
        self._ctrl.update(mode="trajectory", trajectory=trajectory, trajectory_start=self.time)

    def trajectory_progress(self):
        """(active, time into the trajectory s, desired q rad) of the running trajectory."""
        traj = self._ctrl.get("trajectory")
        if traj is None:
            return False, 0.0, None
        t = self.time - self._ctrl["trajectory_start"]
        return True, t, traj.sample(t)[0]

    def stop_arm(self):
        """Hold the arm where it is now (cancels velocity and trajectory commands)."""
        self._ctrl.update(mode="hold", hold=self.arm_positions(), trajectory=None)

    def set_fingers(self, positions: Sequence[float]):
        """Finger goals, 0 open .. 100 closed each; raises ValueError outside [0, 100] or NaN."""
        f = np.asarray(positions, dtype=float).reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f > 100):
            raise ValueError("finger goals must be 3 values in [0, 100], got %s" % (f,))
        self._ctrl["fingers"] = f

    def finger_goals(self):
        return np.array(self._ctrl["fingers"])

    def set_head_pan(self, angle: float):
        lo, hi = self._lower[HEAD_JOINT], self._upper[HEAD_JOINT]
        if not math.isfinite(angle) or not lo <= angle <= hi:
            raise ValueError("head pan %.3f rad outside [%.2f, %.2f]" % (angle, lo, hi))
        self._ctrl["head"] = float(angle)

    def _apply_controls(self):
        c, ctrl, cfg = self.client, self._ctrl, self.config
        forces = [self._max_force[n] * cfg.arm_force_scale for n in ARM_JOINTS]
        if ctrl["mode"] == "velocity" and self.time >= ctrl["velocity_expires"]:
            ctrl.update(mode="hold", hold=self.arm_positions())   # watchdog: stop like the driver
        if ctrl["mode"] == "trajectory":
            traj = ctrl["trajectory"]
            q_des, v_des = traj.sample(self.time - ctrl["trajectory_start"])
            c.setJointMotorControlArray(self.robot, self.arm_idx, pybullet.POSITION_CONTROL,
                                        targetPositions=q_des, targetVelocities=v_des,
                                        forces=forces, positionGains=[0.3] * 6,
                                        velocityGains=[1.0] * 6)
        elif ctrl["mode"] == "velocity":
            v = ctrl["velocity"].copy()
            q = self.arm_positions()
            for i, name in enumerate(ARM_JOINTS):   # never drive through a position limit
                lo, hi = self._lower[name], self._upper[name]
                if lo < hi and ((q[i] <= lo and v[i] < 0) or (q[i] >= hi and v[i] > 0)):
                    v[i] = 0.0
            c.setJointMotorControlArray(self.robot, self.arm_idx, pybullet.VELOCITY_CONTROL,
                                        targetVelocities=v, forces=forces)
        else:
            c.setJointMotorControlArray(self.robot, self.arm_idx, pybullet.POSITION_CONTROL,
                                        targetPositions=ctrl["hold"], targetVelocities=[0.0] * 6,
                                        forces=forces, positionGains=[0.3] * 6,
                                        velocityGains=[1.0] * 6)
        closure, tip = closure_to_angles(ctrl["fingers"], cfg.finger_max_closure, cfg.finger_tip_ratio)
        finger_forces = [cfg.finger_force * cfg.thumb_force_ratio, cfg.finger_force, cfg.finger_force]
        c.setJointMotorControlArray(self.robot, self.finger_idx, pybullet.POSITION_CONTROL,
                                    targetPositions=closure, forces=finger_forces,
                                    positionGains=[0.2] * 3)
        c.setJointMotorControlArray(self.robot, self.tip_idx, pybullet.POSITION_CONTROL,
                                    targetPositions=tip,
                                    forces=[f * 0.5 for f in finger_forces], positionGains=[0.2] * 3)
        c.setJointMotorControl2(self.robot, self.head_idx, pybullet.POSITION_CONTROL,
                                targetPosition=ctrl["head"], force=5.0,
                                maxVelocity=cfg.head_speed)

    def step(self, n: int = 1):
        """Advance physics by n steps of `time_step` s, applying the current commands."""
        for _ in range(n):
            self._step_base(self.config.time_step)
            self._apply_controls()
            self.client.stepSimulation()
            self.time += self.config.time_step
            self._steps += 1
            every = self.config.contact_every
            if every and self._steps % every == 0:
                self._record_contacts()
            traj = self._ctrl.get("trajectory")
            if traj is not None and self.time - self._ctrl["trajectory_start"] > traj.duration + 5.0:
                self.stop_arm()   # long after its end: fall back to a plain hold

    def run(self, seconds: float):
        self.step(int(round(seconds / self.config.time_step)))

    # ------------------------------------------------------------------ camera
    def render(self, intrinsics: Optional[CameraIntrinsics] = None, segmentation=False):
        """Render the head camera: (rgb HxWx3 uint8, depth HxW float32 m with NaN where invalid,
        segmentation HxW int32 body ids or None). Depth is registered to the RGB image."""
        k = intrinsics or self.config.camera
        flags = 0 if segmentation else pybullet.ER_NO_SEGMENTATION_MASK
        with _c_stdout_to_stderr():
            _, _, rgba, zbuf, seg = self.client.getCameraImage(
                k.width, k.height, opengl_view(self.camera_pose()), opengl_projection(k),
                renderer=self._renderer, flags=flags, shadow=0)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3]
        depth = depth_from_zbuffer(k, np.asarray(zbuf).reshape(k.height, k.width))
        if self.config.depth_noise:
            sigma = 0.0012 + 0.0019 * (np.nan_to_num(depth) - 0.4) ** 2
            depth = depth + self._rng.normal(0.0, 1.0, depth.shape).astype(np.float32) * sigma
        seg_img = np.asarray(seg, dtype=np.int32).reshape(k.height, k.width) if segmentation else None
        return rgb, depth, seg_img

    @property
    def renderer_name(self):
        return "egl" if self._renderer == pybullet.ER_BULLET_HARDWARE_OPENGL else "tiny"

    def close(self):
        try:
            with _c_stdout_to_stderr():
                if self._egl_plugin >= 0:
                    self.client.unloadPlugin(self._egl_plugin)
                self.client.disconnect()
        except pybullet.error:
            pass
        self._tmpdir.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
