"""Pinhole RGB-D camera model, in ROS conventions (the head camera's, simulated or real).

Intrinsics follow sensor_msgs/CameraInfo: (cx, cy) with the centre of the top-left pixel at (0, 0).
Poses are of the camera optical frame (z forward, x right, y down, REP-103).
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int = 640
    height: int = 480
    fx: float = 575.0      # px; 640 px over ~58 deg horizontally (structured-light RGB-D camera)
    fy: float = 575.0      # px; ~45 deg vertically
    cx: float = 319.5      # px
    cy: float = 239.5      # px
    near: float = 0.05     # m, clipping planes when rendered (sim.camera)
    far: float = 6.0       # m
    min_range: float = 0.35  # m, closer depth reads as invalid (NaN), like the real sensor
    max_range: float = 4.5   # m

    def scaled(self, width, height):
        """The same field of view at another resolution."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(width, height, self.fx * sx, self.fy * sy,
                                (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                                self.near, self.far, self.min_range, self.max_range)

    def matrix(self):
        """3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_optical):
        """Pixel coordinates (u, v) of Nx3 points in the optical frame (m)."""
        p = np.atleast_2d(points_optical)
        return np.stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                         self.fy * p[:, 1] / p[:, 2] + self.cy], axis=1)


DEPTH_ENCODINGS = ("32FC1", "16UC1", "MONO16")   # REP-118 metres; OpenNI / RealSense millimetres


def check_depth_encoding(encoding):
    """ValueError naming the encoding unless it is one of DEPTH_ENCODINGS."""
    if encoding.upper() not in DEPTH_ENCODINGS:
        raise ValueError("unsupported depth encoding '%s' (32FC1 in m, 16UC1 in mm)" % encoding)


def depth_in_metres(raw, encoding):
    """HxW float32 depth in m of a decoded depth image: 32FC1 is in m, 16UC1 (and mono16) in mm
    (REP-118's integer form, what openni2 and RealSense drivers publish); 0 and NaN (no reading)
    become NaN. ValueError naming the encoding for anything else."""
    check_depth_encoding(encoding)
    metres = encoding.upper() == "32FC1"
    raw = np.asarray(raw)
    if raw.ndim != 2 or raw.dtype.kind != ("f" if metres else "u"):
        raise ValueError("a %s depth image must be HxW %s, got shape %s of %s" % (
            encoding, "float32" if metres else "uint16", raw.shape, raw.dtype))
    depth = raw.astype(np.float32, copy=True)
    if not metres:
        depth *= np.float32(0.001)
    depth[~(depth > 0)] = np.nan
    return depth
