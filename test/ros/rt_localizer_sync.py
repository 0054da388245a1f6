#!/usr/bin/env python3
"""rostest node for test/ros/localizer_sync.test: object_localizer pairs RGB and 16UC1 depth
whose stamps differ by less than ~sync_slop, processes each pair (one ObjectDetection, stamped
with the RGB image, not BAD_INPUT), and, when the stamps drift apart, says why once on /rosout.
"""
import threading
import unittest

import numpy as np
import rospy
import rostest
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import CameraInfo, Image

from vs_grasping.msg import ObjectDetection

W, H = 320, 240
RATE = 10.0                 # Hz of the played camera


class Camera:
    """rgb8 + 16UC1 (mm) images and a plumb_bob camera_info at RATE, depth `offset` s after RGB.
    Stamps are exact multiples of the period (a loaded machine's timer jitter would otherwise
    bring a depth image near the next RGB one); offsets: RGB stamp -> depth offset."""

    def __init__(self):
        self.offset = 0.010
        self.offsets = {}
        self.start, self.n = rospy.Time.now(), 0
        self.rgb = rospy.Publisher("camera/rgb/image_raw", Image, queue_size=2)
        self.depth = rospy.Publisher("camera/depth_registered/image_raw", Image, queue_size=2)
        self.info = rospy.Publisher("camera/rgb/camera_info", CameraInfo, queue_size=2)
        self.timer = rospy.Timer(rospy.Duration(1.0 / RATE), self.publish)

    def publish(self, _event):
        if rospy.is_shutdown():
            return
        t = self.start + rospy.Duration(self.n / RATE)
        self.n += 1
        info = CameraInfo(width=W, height=H, distortion_model="plumb_bob",
                          D=[-0.2, 0.05, 0.0, 0.0, 0.0],
                          K=[280.0, 0, 159.5, 0, 280.0, 119.5, 0, 0, 1],
                          R=[1.0, 0, 0, 0, 1, 0, 0, 0, 1],
                          P=[280.0, 0, 159.5, 0, 0, 280.0, 119.5, 0, 0, 0, 1, 0])
        info.header.stamp, info.header.frame_id = t, "camera_rgb_optical_frame"
        self.info.publish(info)
        rgb = Image(height=H, width=W, encoding="rgb8", step=3 * W,
                    data=np.full((H, W, 3), 90, np.uint8).tobytes())
        rgb.header = info.header
        depth = Image(height=H, width=W, encoding="16UC1", step=2 * W,
                      data=np.full((H, W), 1200, np.uint16).tobytes())
        depth.header.stamp = t + rospy.Duration(self.offset)
        depth.header.frame_id = info.header.frame_id
        self.offsets[t] = self.offset
        self.rgb.publish(rgb)
        self.depth.publish(depth)


class TestLocalizerSync(unittest.TestCase):
    def test_near_stamps_pair_and_drifting_stamps_are_reported_once(self):
        lock = threading.Lock()
        detections, warnings = [], []

        def on_log(m):
            if m.name.endswith("object_localizer") and m.level == Log.WARN and "pair" in m.msg:
                with lock:
                    warnings.append(m.msg)

        def on_detection(m):
            with lock:
                detections.append(m)
        rospy.Subscriber("/rosout", Log, on_log, queue_size=50)
        rospy.Subscriber("object_localizer/detection", ObjectDetection, on_detection,
                         queue_size=20)
        cam = Camera()
        deadline = rospy.Time.now() + rospy.Duration(120.0)   # the node loads its model first
        while len(detections) < 3 and rospy.Time.now() < deadline:
            rospy.sleep(0.1)
        with lock:
            got = list(detections)
        self.assertGreaterEqual(len(got), 3, "no detections from pairs 10 ms apart")
        for d in got:
            self.assertNotEqual(d.status, ObjectDetection.BAD_INPUT, d.message)
            self.assertEqual(cam.offsets.get(d.header.stamp), 0.010)   # the RGB image's stamp
        self.assertFalse(warnings, warnings)

        cam.offset = 0.060                                     # past ~sync_slop: no pairs
        rospy.sleep(5.5)                                       # > 2 s of silence, twice over
        with lock:
            # (a pair from before the switch may still have been in the detector)
            late = [d.header.stamp.to_sec() for d in detections
                    if cam.offsets.get(d.header.stamp) != 0.010]
            self.assertFalse(late, "images 60 ms apart were paired")
            self.assertEqual(len(warnings), 1, warnings)         # once
            # depth 60 ms after its RGB is 40 ms before the next RGB: the nearest stamps
            self.assertIn("differ by 0.040 s", warnings[0])
        cam.timer.shutdown()


if __name__ == "__main__":
    rospy.init_node("rt_localizer_sync")
    rostest.rosrun("vs_grasping", "object_localizer_sync", TestLocalizerSync)
