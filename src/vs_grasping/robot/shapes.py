"""The robot's URDF collision primitives (boxes, cylinders, spheres) and the distance of points to
them. Shared by the scene map's self filter (mapping.octomap_core) and the arm's collision
checker (planning.collision).

Frames and units: a Shape's `origin` is its pose in its link (4x4, m); points and link poses are
in one root frame (e.g. base_link), m.
"""
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import PyKDL as kdl

from vs_grasping.robot.chain import frame_to_matrix


def _rpy_matrix(xyz, rpy):
    t = np.eye(4)
    t[:3, :3] = frame_to_matrix(kdl.Frame(kdl.Rotation.RPY(*rpy)))[:3, :3]
    t[:3, 3] = xyz
    return t


@dataclass(frozen=True)
class Shape:
    """One URDF collision primitive of a link: kind 'box' (size = 3 edges), 'cylinder'
    (size = radius, length; axis = z), 'sphere' (size = radius,); `origin` 4x4 in the link, m."""
    link: str
    kind: str
    size: tuple
    origin: np.ndarray


def collision_shapes(urdf_xml, links=None):
    """Dict link name -> list of Shape from the URDF's <collision> elements (meshes ignored)."""
    robot = ET.fromstring(urdf_xml)
    out = {}
    for link in robot.findall("link"):
        name = link.get("name")
        if links is not None and name not in links:
            continue
        for col in link.findall("collision"):
            origin = col.find("origin")
            xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                      else "0 0 0").split()]
            geom = col.find("geometry")
            t = _rpy_matrix(xyz, rpy)
            if geom.find("box") is not None:
                size = tuple(float(v) for v in geom.find("box").get("size").split())
                out.setdefault(name, []).append(Shape(name, "box", size, t))
            elif geom.find("cylinder") is not None:
                c = geom.find("cylinder")
                out.setdefault(name, []).append(
                    Shape(name, "cylinder", (float(c.get("radius")), float(c.get("length"))), t))
            elif geom.find("sphere") is not None:
                out.setdefault(name, []).append(
                    Shape(name, "sphere", (float(geom.find("sphere").get("radius")),), t))
    return out


def _box_distance(p, half):
    """Signed-ish distance (>= 0 outside, 0 inside) of points p (N,3) to a centred box."""
    d = np.abs(p) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(np.max(d, axis=-1), 0.0)


def _cylinder_distance(p, radius, length):
    """Distance (negative inside) of points to a z-axis cylinder centred at the origin."""
    dr = np.hypot(p[..., 0], p[..., 1]) - radius
    dz = np.abs(p[..., 2]) - length / 2
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return outside + np.minimum(np.maximum(dr, dz), 0.0)


def shape_distance(points, shape, pose=np.eye(4)):
    """Distance (m, negative inside) from points (N,3, root frame) to a Shape whose link has pose
    `pose` in the root frame."""
    t = pose @ shape.origin
    local = (np.asarray(points) - t[:3, 3]) @ t[:3, :3]
    if shape.kind == "box":
        return _box_distance(local, 0.5 * np.array(shape.size))
    if shape.kind == "cylinder":
        return _cylinder_distance(local, *shape.size)
    return np.linalg.norm(local, axis=-1) - shape.size[0]
