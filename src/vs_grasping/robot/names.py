"""Names of the robot's joints, links and frames (the URDF's and REP-103/105's), in one place."""

ARM_JOINTS = tuple("j2s6s300_joint_%d" % i for i in range(1, 7))
"""The six arm joints, shoulder to wrist (the order of every joint vector in the package)."""
FINGER_JOINTS = tuple("j2s6s300_joint_finger_%d" % i for i in range(1, 4))
"""Proximal finger joints; finger 1 is the thumb."""
FINGER_TIP_JOINTS = tuple("j2s6s300_joint_finger_tip_%d" % i for i in range(1, 4))
HEAD_JOINT = "head_pan_joint"

BASE_FRAME = "base_link"
# REP-105 frames of the mobile base: base_footprint is base_link on the floor, odom its
# odometry frame (in simulation the world: base_link at the start pose)
FOOTPRINT_FRAME = "base_footprint"
ODOM_FRAME = "odom"
"""The robot body's frame (REP-105); the planning frame."""
ARM_ROOT_FRAME = "j2s6s300_link_base"
"""The arm's root link (frame 0 of the servo law)."""
ARM_CORRECTION_FRAME = "arm_mount_correction"
"""Only in a model loaded with a calibration's correction (urdf/mbot_kinova.urdf.xacro)."""
END_EFFECTOR_FRAME = "j2s6s300_end_effector"
HAND_FRAME = "hand_tool"
"""The hand point h: the centre the fingers close on."""
CAMERA_OPTICAL_FRAME = "camera_rgb_optical_frame"
"""The head camera's optical frame (z forward, x right, y down)."""
TARGET_FRAME = "target_object"
"""The measured object point g (tf child frame published by object_localizer)."""
WRIST_TAG_LINKS = ("wrist_tag_0", "wrist_tag_1", "wrist_tag_2")
"""The wrist's AprilTag plates; tag 0 is the bundle's main tag."""
FINGER_LINKS = tuple("j2s6s300_link_finger_%d" % i for i in range(1, 4))
FINGER_TIP_LINKS = tuple("j2s6s300_link_finger_tip_%d" % i for i in range(1, 4))
