"""Rendering the pinhole camera (vs_grasping.robot.camera.CameraIntrinsics) with OpenGL
conventions: projection and view matrices for PyBullet, metric depth from its z-buffer.
"""
import numpy as np


def opengl_projection(k):
    """Column-major OpenGL projection matrix (16 floats) matching the intrinsics `k` exactly."""
    w, h, n, f = k.width, k.height, k.near, k.far
    cx_gl, cy_gl = k.cx + 0.5, k.cy + 0.5   # pixel-centre offset of OpenGL rasterisation
    m = np.array([
        [2.0 * k.fx / w, 0.0, 1.0 - 2.0 * cx_gl / w, 0.0],
        [0.0, 2.0 * k.fy / h, 2.0 * cy_gl / h - 1.0, 0.0],
        [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
        [0.0, 0.0, -1.0, 0.0]])
    return m.T.reshape(-1).tolist()


def depth_from_zbuffer(k, zbuffer):
    """Metric depth along the optical axis (m, float32) from OpenGL z-buffer values in [0, 1];
    out-of-range pixels become NaN (REP-118)."""
    n, f = np.float32(k.near), np.float32(k.far)
    depth = (f * n) / (f - (f - n) * np.asarray(zbuffer, dtype=np.float32))
    depth[(depth < k.min_range) | (depth > k.max_range)] = np.nan
    return depth


# The OpenGL camera looks along -z with y up; the optical frame looks along +z with y down.
OPTICAL_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_view(world_T_optical):
    """Column-major OpenGL view matrix (16 floats) for a camera whose optical frame has pose
    world_T_optical (4x4, m)."""
    world_T_gl = world_T_optical @ OPTICAL_TO_OPENGL
    return np.linalg.inv(world_T_gl).T.reshape(-1).tolist()
