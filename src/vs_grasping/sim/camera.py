"""Pinhole RGB-D camera model for PyBullet rendering, in ROS conventions.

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
    near: float = 0.05     # m, clipping plane for rendering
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

    def opengl_projection(self):
        """Column-major OpenGL projection matrix (16 floats) matching K exactly."""
        w, h, n, f = self.width, self.height, self.near, self.far
        cx_gl, cy_gl = self.cx + 0.5, self.cy + 0.5   # pixel-centre offset of OpenGL rasterisation
        m = np.array([
            [2.0 * self.fx / w, 0.0, 1.0 - 2.0 * cx_gl / w, 0.0],
            [0.0, 2.0 * self.fy / h, 2.0 * cy_gl / h - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0]])
        return m.T.reshape(-1).tolist()

    def depth_from_zbuffer(self, zbuffer):
        """Metric depth along the optical axis (m, float32) from OpenGL z-buffer values in [0, 1];
        out-of-range pixels become NaN (REP-118)."""
        n, f = np.float32(self.near), np.float32(self.far)
        depth = (f * n) / (f - (f - n) * np.asarray(zbuffer, dtype=np.float32))
        depth[(depth < self.min_range) | (depth > self.max_range)] = np.nan
        return depth

    def project(self, points_optical):
        """Pixel coordinates (u, v) of Nx3 points in the optical frame (m)."""
        p = np.atleast_2d(points_optical)
        return np.stack([self.fx * p[:, 0] / p[:, 2] + self.cx,
                         self.fy * p[:, 1] / p[:, 2] + self.cy], axis=1)


# The OpenGL camera looks along -z with y up; the optical frame looks along +z with y down.
OPTICAL_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_view(world_T_optical):
    """Column-major OpenGL view matrix (16 floats) for a camera whose optical frame has pose
    world_T_optical (4x4, m)."""
    world_T_gl = world_T_optical @ OPTICAL_TO_OPENGL
    return np.linalg.inv(world_T_gl).T.reshape(-1).tolist()
