"""The robot as data, the ground floor of the package: joint, frame and link names, the finger
closure mapping, the URDF model and its KDL chains, named poses, the camera model, joint
trajectories, small geometry helpers. No ROS, no pybullet: every other sub-package builds on it.
"""
