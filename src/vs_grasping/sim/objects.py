"""Catalogue of the five benchmark objects and the dining table, built from PyBullet primitives.

Every object's body frame sits at the centre of its bottom face (z up), so placing an object on the
table means putting that frame on the table top. Sizes in metres, masses in kilograms. Each object
has its own colours so a detector can tell them apart; class names follow COCO.
"""
import math
from dataclasses import dataclass, field
from typing import List, Tuple

import numpy as np


@dataclass(frozen=True)
class Part:
    """One primitive of an object, in the object's bottom-centre frame."""
    shape: str                         # "cylinder", "box" or "sphere"
    size: Tuple[float, ...]            # cylinder (radius, height); box (x, y, z); sphere (radius,)
    position: Tuple[float, float, float]
    rgba: Tuple[float, float, float, float]
    collides: bool = True


@dataclass(frozen=True)
class ObjectSpec:
    object_id: str
    class_name: str                    # COCO class name used by the detector
    height: float                      # m, bottom to top
    width: float                       # m, largest horizontal extent of the body (no handle)
    mass: float                        # kg
    lateral_friction: float
    parts: List[Part] = field(default_factory=list)


def _cyl(r, h, z0, rgba, collides=True):
    return Part("cylinder", (r, h), (0.0, 0.0, z0 + h / 2.0), rgba, collides)


OBJECTS = {
    # 0.5 l water bottle, 6.5 cm x 21 cm: clear-blue body, white label band, blue cap.
    "water_bottle": ObjectSpec(
        "water_bottle", "bottle", 0.21, 0.065, 0.35, 0.9, [
            _cyl(0.0325, 0.165, 0.0, (0.55, 0.75, 0.95, 1.0)),
            _cyl(0.0330, 0.06, 0.06, (0.95, 0.95, 0.97, 1.0), collides=False),
            _cyl(0.020, 0.030, 0.165, (0.55, 0.75, 0.95, 1.0)),
            _cyl(0.0145, 0.015, 0.195, (0.05, 0.2, 0.75, 1.0)),
        ]),
    # Tall mug, 8 x 12 cm, dark red with a handle on its +x side.
    "tall_mug": ObjectSpec(
        "tall_mug", "cup", 0.12, 0.08, 0.30, 0.8, [
            _cyl(0.040, 0.12, 0.0, (0.65, 0.08, 0.08, 1.0)),
            Part("box", (0.012, 0.014, 0.075), (0.052, 0.0, 0.06), (0.65, 0.08, 0.08, 1.0)),
            _cyl(0.0395, 0.004, 0.1185, (0.25, 0.12, 0.06, 1.0), collides=False),
        ]),
    # Large coffee cup, 9 x 9.5 cm: white paper cup with a green band and brown lid.
    "coffee_cup": ObjectSpec(
        "coffee_cup", "cup", 0.095, 0.09, 0.25, 0.8, [
            _cyl(0.045, 0.095, 0.0, (0.96, 0.96, 0.92, 1.0)),
            _cyl(0.0455, 0.03, 0.035, (0.10, 0.55, 0.25, 1.0), collides=False),
            _cyl(0.0452, 0.006, 0.092, (0.35, 0.2, 0.1, 1.0), collides=False),
        ]),
    # Espresso cup, 6 x 5.5 cm, yellow.
    "espresso_cup": ObjectSpec(
        "espresso_cup", "cup", 0.055, 0.06, 0.10, 0.8, [
            _cyl(0.030, 0.055, 0.0, (0.95, 0.80, 0.10, 1.0)),
            Part("box", (0.008, 0.010, 0.03), (0.036, 0.0, 0.028), (0.95, 0.80, 0.10, 1.0)),
        ]),
    # Orange, 7.5 cm sphere.
    "orange": ObjectSpec(
        "orange", "orange", 0.075, 0.075, 0.15, 1.0, [
            Part("sphere", (0.0375,), (0.0, 0.0, 0.0375), (1.0, 0.50, 0.05, 1.0)),
        ]),
    # --- New instances of the classes, never in the detector's training data (evaluation only).
    # Small bottle, 5 x 15 cm, 0.2 kg: green-tinted body, orange label, white cap.
    "small_bottle": ObjectSpec(
        "small_bottle", "bottle", 0.15, 0.05, 0.20, 0.9, [
            _cyl(0.025, 0.115, 0.0, (0.55, 0.85, 0.60, 1.0)),
            _cyl(0.0255, 0.04, 0.04, (0.95, 0.55, 0.15, 1.0), collides=False),
            _cyl(0.016, 0.022, 0.115, (0.55, 0.85, 0.60, 1.0)),
            _cyl(0.0115, 0.013, 0.137, (0.97, 0.97, 0.97, 1.0)),
        ]),
    # Short mug, 8.5 x 8 cm, navy blue with a handle on its +x side.
    "short_mug": ObjectSpec(
        "short_mug", "cup", 0.08, 0.085, 0.25, 0.8, [
            _cyl(0.0425, 0.08, 0.0, (0.12, 0.20, 0.55, 1.0)),
            Part("box", (0.012, 0.014, 0.05), (0.0545, 0.0, 0.04), (0.12, 0.20, 0.55, 1.0)),
            _cyl(0.042, 0.004, 0.0785, (0.85, 0.85, 0.80, 1.0), collides=False),
        ]),
    # Paper cup, tapered: 5.4 cm at the bottom to 7 cm at the top, 9 cm tall, kraft brown with a
    # red band (three stacked cylinders stand in for the cone).
    "paper_cup": ObjectSpec(
        "paper_cup", "cup", 0.09, 0.07, 0.05, 0.8, [
            _cyl(0.0285, 0.03, 0.0, (0.78, 0.62, 0.42, 1.0)),
            _cyl(0.0315, 0.03, 0.03, (0.80, 0.15, 0.12, 1.0)),
            _cyl(0.0350, 0.03, 0.06, (0.78, 0.62, 0.42, 1.0)),
        ]),
}
"""Objects by id (DESIGN.md): the five benchmark objects (water_bottle, tall_mug, coffee_cup,
espresso_cup, orange) and the new instances of EVALUATION_ONLY."""

BENCHMARK_OBJECTS = ("water_bottle", "tall_mug", "coffee_cup", "espresso_cup", "orange")
"""The reference benchmark's objects (the detector is trained on these, randomised)."""
EVALUATION_ONLY = ("small_bottle", "short_mug", "paper_cup")
"""New instances of the classes that no training data may show: they measure how the detector
and the grasp choice generalise."""


def footprint_radius(spec):
    """Radius (m) of the smallest vertical cylinder about the object's axis that holds all its
    parts (a mug's handle included): its footprint seen from above. spec: an ObjectSpec."""
    r = 0.0
    for part in spec.parts:
        px, py = part.position[0], part.position[1]
        if part.shape == "box":
            ext = math.hypot(abs(px) + part.size[0] / 2, abs(py) + part.size[1] / 2)
        else:
            ext = math.hypot(px, py) + part.size[0]
        r = max(r, ext)
    return r


def visible_surface_point(object_id, centre_xy, viewer_xy, table_height):
    """Ground truth stand-in for the perception's object point (for tests and scoring only): the
    point of the object's near side seen from viewer_xy, at the object's centre height.

    centre_xy: the object's vertical axis (m, base_link x y); viewer_xy: the camera or the head's
    pan axis (m); table_height: the table top the object stands on (m). Returns (3,) in m."""
    spec = OBJECTS[object_id]
    centre = np.asarray(centre_xy, float)[:2]
    sight = centre - np.asarray(viewer_xy, float)[:2]
    sight /= np.linalg.norm(sight)
    return np.array([*(centre - sight * spec.width / 2), table_height + spec.height / 2])


TABLE_HEIGHT_RANGE = (0.55, 0.90)      # m, table tops the simulator builds (and scenarios take)
TABLE_WIDTH_RANGE = (0.60, 2.00)       # m, along base_link y
TABLE_DEPTH_RANGE = (0.50, 1.50)       # m, along base_link x


@dataclass(frozen=True)
class TableSpec:
    """The dining table in front of the robot (base_link frame, m); 74 cm x 1.20 x 0.80 m by
    default. Any height in TABLE_HEIGHT_RANGE, width / depth in TABLE_WIDTH_RANGE /
    TABLE_DEPTH_RANGE (`validate`). A resized table keeps its near edge and centre line, so the
    table grid frame (`grid_origin`: `grid_inset` m behind the near edge, on the centre line,
    z = `height`) moves with the near edge only."""
    height: float = 0.74               # top surface above the floor (base_link z = 0)
    near_edge_x: float = 0.36          # m in front of base_link
    depth: float = 0.80                # along base x
    width: float = 1.20                # along base y
    centre_y: float = -0.10
    thickness: float = 0.03
    rgba: Tuple[float, float, float, float] = (0.62, 0.45, 0.30, 1.0)
    grid_inset: float = 0.14           # m from the near edge to the grid's near row

    def validate(self) -> "TableSpec":
        """self, or ValueError naming the field and its range."""
        for name, (lo, hi) in (("height", TABLE_HEIGHT_RANGE), ("width", TABLE_WIDTH_RANGE),
                               ("depth", TABLE_DEPTH_RANGE)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
                raise ValueError("table %s %r m outside [%.2f, %.2f] m" % (name, v, lo, hi))
        if not 0.01 <= self.thickness < self.height:
            raise ValueError("table thickness %r m must be in [0.01, height)" % self.thickness)
        if not 0.0 <= self.grid_inset < self.depth:
            raise ValueError("table grid_inset %r m must be in [0, depth)" % self.grid_inset)
        return self

    @property
    def grid_origin(self) -> Tuple[float, float]:
        """base_link xy (m) of the table grid frame's origin (the grid's near-row centre)."""
        return (self.near_edge_x + self.grid_inset, self.centre_y)
