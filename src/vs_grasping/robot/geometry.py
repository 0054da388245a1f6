"""Homogeneous transforms (4x4 numpy, m) <-> position + quaternion (x, y, z, w), via PyKDL."""
import math

import numpy as np
import PyKDL


def matrix_to_position_quaternion(m):
    """(position (3,), quaternion (x, y, z, w)) of a 4x4 pose."""
    r = PyKDL.Rotation(*np.asarray(m, dtype=float)[:3, :3].reshape(-1).tolist())
    return np.array(m[:3, 3], dtype=float), np.array(r.GetQuaternion())


def position_quaternion_to_matrix(position, quaternion_xyzw):
    r = PyKDL.Rotation.Quaternion(*[float(v) for v in quaternion_xyzw])
    m = np.eye(4)
    m[:3, :3] = np.array([[r[i, j] for j in range(3)] for i in range(3)])
    m[:3, 3] = position
    return m


def rotation_angle(r):
    """Angle (rad, 0..pi) of a 3x3 rotation matrix, accurate near 0 and pi."""
    s = 0.5 * math.sqrt((r[2, 1] - r[1, 2]) ** 2 + (r[0, 2] - r[2, 0]) ** 2
                        + (r[1, 0] - r[0, 1]) ** 2)
    c = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    return math.atan2(s, c)
