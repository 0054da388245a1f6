"""The wrist tag bundle: three AprilTags (36h11) rigidly mounted around the Kinova wrist.

Frames and units: the bundle frame is the frame of the main tag (tag 0, `wrist_tag_0`): z out of
the plate towards a viewer, x to the right and y up in the tag image (AprilTag/OpenCV convention,
urdf/wrist_tags.xacro). Every pose here is a 4x4 homogeneous matrix, translation in metres.

    bundle = TagBundle.from_urdf(load_robot_urdf(), tag_size=0.04)
    bundle.tag_pose(1)          # pose of tag 1 in the bundle frame
    bundle.tool_pose            # pose of hand_tool (the hand point h) in the bundle frame
    bundle.object_points(1)     # 4x3 corners of tag 1's black square in the bundle frame

Corner order is OpenCV's (aruco) order, seen from the front of the tag: top-left, top-right,
bottom-right, bottom-left, i.e. (-s/2, +s/2), (+s/2, +s/2), (+s/2, -s/2), (-s/2, -s/2) in the
tag's own frame for a black square of edge s.

No ROS here: the geometry is read from a URDF XML string (the fixed joints from the mount link to
each tag link and to the tool link) or from a bundle YAML file (`from_yaml`, `to_dict`).
"""
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import yaml

from vs_grasping.robot.geometry import matrix_to_position_quaternion, position_quaternion_to_matrix
from vs_grasping.robot.chain import fixed_transform

DEFAULT_TAG_LINKS = {0: "wrist_tag_0", 1: "wrist_tag_1", 2: "wrist_tag_2"}
DEFAULT_MOUNT_LINK = "j2s6s300_link_6"
DEFAULT_TOOL_LINK = "hand_tool"


def square_corners(size):
    """4x3 corners (m) of a square of edge `size` in its own frame, OpenCV aruco order."""
    h = 0.5 * size
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def _check_pose(name, t):
    t = np.asarray(t, dtype=float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError("%s must be a finite 4x4 matrix" % name)
    r = t[:3, :3]
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0:
        raise ValueError("%s: rotation block is not a rotation matrix" % name)
    return t


@dataclass(frozen=True)
class TagBundle:
    """Tags rigidly attached to one body, with the tool point they locate.

    tag_size: edge of each tag's black square, m (the AprilTag "size").
    tag_poses: {tag id: 4x4 pose of that tag in the bundle frame}; the main tag's is identity.
    tool_pose: 4x4 pose of the tool frame (hand_tool) in the bundle frame, m.
    main_id: id of the tag whose frame is the bundle frame.
    """
    tag_size: float
    tag_poses: Mapping[int, np.ndarray]
    tool_pose: np.ndarray
    main_id: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.tag_size) and 0.0 < self.tag_size < 1.0):
            raise ValueError("tag_size must be in (0, 1) m, got %r" % (self.tag_size,))
        if not self.tag_poses:
            raise ValueError("a tag bundle needs at least one tag")
        poses = {}
        for tag_id, t in self.tag_poses.items():
            if int(tag_id) != tag_id or tag_id < 0:
                raise ValueError("tag ids must be non-negative integers, got %r" % (tag_id,))
            poses[int(tag_id)] = _check_pose("pose of tag %d" % tag_id, t)
        if self.main_id not in poses:
            raise ValueError("main tag %d is not in the bundle (%s)"
                             % (self.main_id, sorted(poses)))
        if np.abs(poses[self.main_id] - np.eye(4)).max() > 1e-6:
            raise ValueError("the main tag's pose in the bundle frame must be the identity")
        object.__setattr__(self, "tag_poses", poses)
        object.__setattr__(self, "tool_pose", _check_pose("tool_pose", self.tool_pose))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, urdf_xml, tag_size, tag_links: Mapping[int, str] = None,
                  mount_link=DEFAULT_MOUNT_LINK, tool_link=DEFAULT_TOOL_LINK, main_id=0):
        """Bundle geometry from the fixed joints of a URDF: mount_link -> each tag link and
        mount_link -> tool_link. tag_links: {id: link name} (default wrist_tag_0..2 = ids 0..2)."""
        tag_links = dict(DEFAULT_TAG_LINKS if tag_links is None else tag_links)
        if main_id not in tag_links:
            raise ValueError("main tag %d has no link in %s" % (main_id, tag_links))
        mount_t_main = fixed_transform(urdf_xml, mount_link, tag_links[main_id], rigid=True)
        main_t_mount = np.linalg.inv(mount_t_main)
        poses = {i: main_t_mount @ fixed_transform(urdf_xml, mount_link, link, rigid=True)
                 for i, link in tag_links.items()}
        poses[main_id] = np.eye(4)
        tool = main_t_mount @ fixed_transform(urdf_xml, mount_link, tool_link, rigid=True)
        return cls(float(tag_size), poses, tool, main_id)

    @classmethod
    def from_dict(cls, data):
        """From {'tag_size': m, 'main_id': int, 'tags': {id: {'position': [x, y, z],
        'orientation': [qx, qy, qz, qw]}}, 'tool': {'position', 'orientation'}} (bundle frame)."""
        try:
            tags = {int(i): position_quaternion_to_matrix(p["position"], p["orientation"])
                    for i, p in data["tags"].items()}
            tool = position_quaternion_to_matrix(data["tool"]["position"],
                                                 data["tool"]["orientation"])
            return cls(float(data["tag_size"]), tags, tool, int(data.get("main_id", 0)))
        except (KeyError, TypeError, AttributeError) as e:
            raise ValueError("malformed tag bundle description: %s" % e) from None

    @classmethod
    def from_yaml(cls, path):
        """Load a bundle file written by `to_dict` (see from_dict for the layout)."""
        with open(path) as f:
            return cls.from_dict(yaml.safe_load(f) or {})

    def to_dict(self):
        def pq(t):
            p, q = matrix_to_position_quaternion(t)
            return {"position": [float(v) for v in p], "orientation": [float(v) for v in q]}
        return {"tag_size": self.tag_size, "main_id": self.main_id,
                "tags": {i: pq(t) for i, t in sorted(self.tag_poses.items())},
                "tool": pq(self.tool_pose)}

    # ------------------------------------------------------------------ geometry
    @property
    def ids(self):
        """Tag ids of the bundle, sorted."""
        return tuple(sorted(self.tag_poses))

    def tag_pose(self, tag_id):
        """4x4 pose of tag `tag_id` in the bundle frame (m)."""
        return self.tag_poses[tag_id]

    def object_points(self, tag_id):
        """4x3 corners (m, bundle frame) of tag `tag_id`'s black square, OpenCV corner order."""
        t = self.tag_poses[tag_id]
        return square_corners(self.tag_size) @ t[:3, :3].T + t[:3, 3]

    def plate_points(self, tag_id, fraction=0.8, n=5):
        """n x n grid of points (m, bundle frame) on the tag's plane, covering the central
        `fraction` of its black square (used to compare with the depth image)."""
        s = np.linspace(-0.5, 0.5, n) * fraction * self.tag_size
        gx, gy = np.meshgrid(s, s)
        local = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
        t = self.tag_poses[tag_id]
        return local @ t[:3, :3].T + t[:3, 3]
