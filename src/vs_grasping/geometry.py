"""Homogeneous transforms (4x4 numpy, m) <-> position + quaternion (x, y, z, w), via PyKDL."""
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
