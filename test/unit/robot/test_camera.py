"""robot.camera's depth conversion (ROS-free): the encodings real RGB-D drivers publish."""
import numpy as np
import pytest

from vs_grasping.robot.camera import depth_in_metres


def test_16uc1_millimetres_become_metres_and_zero_is_no_reading():
    mm = np.array([[0, 1000], [1500, 65535]], np.uint16)
    d = depth_in_metres(mm, "16UC1")
    assert d.dtype == np.float32 and np.isnan(d[0, 0])
    np.testing.assert_allclose(d[[0, 1, 1], [1, 0, 1]], [1.0, 1.5, 65.535], rtol=1e-6)
    np.testing.assert_allclose(depth_in_metres(mm, "mono16")[0, 1], 1.0)
    assert mm[0, 1] == 1000                              # the input is not changed


def test_32fc1_stays_in_metres_with_zero_and_nan_invalid():
    m = np.array([[1.25, 0.0], [np.nan, -1.0]], np.float32)
    d = depth_in_metres(m, "32FC1")
    assert d[0, 0] == 1.25 and np.isnan(d[0, 1]) and np.isnan(d[1, 0]) and np.isnan(d[1, 1])


def test_other_encodings_and_mismatched_arrays_are_refused_by_name():
    for bad in ("rgb8", "8UC1", "16SC1"):
        with pytest.raises(ValueError, match=bad):
            depth_in_metres(np.zeros((2, 2), np.uint16), bad)
    with pytest.raises(ValueError, match="16UC1 depth image must be HxW uint16"):
        depth_in_metres(np.zeros((2, 2), np.float32), "16UC1")
    with pytest.raises(ValueError, match="32FC1"):
        depth_in_metres(np.zeros((2, 2, 3), np.float32), "32FC1")
