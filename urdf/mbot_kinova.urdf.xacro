<?xml version="1.0"?>
<!--
  MBot-like service robot with a Kinova j2s6s300 arm in its right side and an RGB-D camera on a pan
  head. All lengths in metres, angles in radians.

  Usage:
    xacro mbot_kinova.urdf.xacro                                   # the true robot (simulator)
    xacro mbot_kinova.urdf.xacro arm_mount_error:="0 -0.08 0 0 0 0" # what a mis-measured stack believes

  Args:
    arm_mount_xyz, arm_mount_rpy  measured pose of the arm root j2s6s300_link_base in base_link.
    arm_mount_error               "x y z roll pitch yaw" added in base_link axes before the arm mount:
                                  the believed arm root is the true one moved by this offset.
    camera_mount_error            "x y z roll pitch yaw" added in head_pan_link axes before the camera mount.
    arm_mount_correction          "x y z roll pitch yaw" from calibrate_arm_mount's YAML (the launch
                                  files' arm_mount_correction:=FILE, through scripts/robot_description),
                                  or empty: the correction goes in base_link axes in front of
                                  everything else on the arm's side (base_link -> arm_mount_correction
                                  -> arm_mount -> arm root), so the corrected model is the measured one
                                  whatever the model was. Empty = no such link (the true robot's tree).
  The simulator always loads the true model (zero errors); only the control stack's
  robot_description may carry errors.
-->
<robot name="mbot_kinova" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="arm_mount_xyz" default="0.06 -0.15 0.76"/>
  <xacro:arg name="arm_mount_rpy" default="1.5707963267949 0 0"/>
  <xacro:arg name="arm_mount_error" default="0 0 0 0 0 0"/>
  <xacro:arg name="camera_mount_error" default="0 0 0 0 0 0"/>
  <xacro:arg name="arm_mount_correction" default=""/>

  <xacro:include filename="$(find vs_grasping)/urdf/j2s6s300.xacro"/>
  <xacro:include filename="$(find vs_grasping)/urdf/wrist_tags.xacro"/>

  <xacro:property name="ame" value="$(arg arm_mount_error)"/>
  <xacro:property name="cme" value="$(arg camera_mount_error)"/>
  <xacro:property name="ame_v" value="${ame.split()}"/>
  <xacro:property name="cme_v" value="${cme.split()}"/>
  <xacro:property name="amc" value="$(arg arm_mount_correction)"/>
  <xacro:property name="amc_v" value="${amc.split()}"/>

  <!-- A frame-only link; a token inertia keeps PyBullet from giving it a default 1 kg. -->
  <xacro:macro name="frame_link" params="name">
    <link name="${name}">
      <inertial>
        <mass value="0.001"/>
        <origin xyz="0 0 0"/>
        <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
      </inertial>
    </link>
  </xacro:macro>

  <material name="body_white"><color rgba="0.92 0.92 0.9 1"/></material>
  <material name="body_grey"><color rgba="0.3 0.3 0.32 1"/></material>

  <!-- base_link on the floor at the centre of the robot, x forward, z up (REP-103/105). -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.25" length="0.30"/></geometry>
      <material name="body_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.25" length="0.30"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.02 0 0.65" rpy="0 0 0"/>
      <geometry><box size="0.26 0.30 0.70"/></geometry>
      <material name="body_white"/>
    </visual>
    <collision>
      <origin xyz="-0.02 0 0.65" rpy="0 0 0"/>
      <geometry><box size="0.26 0.30 0.70"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.02 0 1.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="body_grey"/>
    </visual>
    <!-- no inertial: KDL does not support one on the root; the simulator fixes the base -->
  </link>

  <!-- Head: a pan servo (about +/-1.5 rad) on top of the torso. -->
  <joint name="head_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="head_pan_link"/>
    <origin xyz="-0.02 0 1.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="5" velocity="1.5"/>
  </joint>
  <link name="head_pan_link">
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.16 0.22 0.12"/></geometry>
      <material name="body_white"/>
    </visual>
    <inertial>
      <mass value="0.5"/>
      <origin xyz="0 0 0.06"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>

  <!-- Camera mount error (zero in the true model), in head_pan_link axes. -->
  <joint name="camera_mount_error_joint" type="fixed">
    <parent link="head_pan_link"/>
    <child link="camera_mount"/>
    <origin xyz="${cme_v[0]} ${cme_v[1]} ${cme_v[2]}" rpy="${cme_v[3]} ${cme_v[4]} ${cme_v[5]}"/>
  </joint>
  <xacro:frame_link name="camera_mount"/>

  <!-- RGB-D camera 1.17 m above the floor, pitched 0.6 rad down to see a 74 cm table in front. -->
  <joint name="camera_joint" type="fixed">
    <parent link="camera_mount"/>
    <child link="camera_link"/>
    <origin xyz="0.09 0 0.12" rpy="0 0.6 0"/>
  </joint>
  <link name="camera_link">
    <visual>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.18 0.04"/></geometry>
      <material name="body_grey"/>
    </visual>
    <inertial>
      <mass value="0.2"/>
      <origin xyz="0 0 0"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
  <joint name="camera_rgb_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera_rgb_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267949 0 -1.5707963267949"/>
  </joint>
  <xacro:frame_link name="camera_rgb_optical_frame"/>

  <!-- The calibration's correction (calibrate_arm_mount), only when one is given. -->
  <xacro:if value="${amc != ''}">
    <joint name="arm_mount_correction_joint" type="fixed">
      <parent link="base_link"/>
      <child link="arm_mount_correction"/>
      <origin xyz="${amc_v[0]} ${amc_v[1]} ${amc_v[2]}" rpy="${amc_v[3]} ${amc_v[4]} ${amc_v[5]}"/>
    </joint>
    <xacro:frame_link name="arm_mount_correction"/>
  </xacro:if>

  <!-- Arm mount error (zero in the true model), in base_link axes. -->
  <joint name="arm_mount_error_joint" type="fixed">
    <parent link="${'arm_mount_correction' if amc != '' else 'base_link'}"/>
    <child link="arm_mount"/>
    <origin xyz="${ame_v[0]} ${ame_v[1]} ${ame_v[2]}" rpy="${ame_v[3]} ${ame_v[4]} ${ame_v[5]}"/>
  </joint>
  <xacro:frame_link name="arm_mount"/>

  <!-- The arm's root in the torso's right side, its j1 axis pointing to the robot's right. -->
  <xacro:j2s6s300 parent="arm_mount" prefix="j2s6s300_">
    <origin xyz="$(arg arm_mount_xyz)" rpy="$(arg arm_mount_rpy)"/>
  </xacro:j2s6s300>

  <xacro:wrist_tags parent="j2s6s300_link_6"/>

  <!-- hand_tool: the point h that servoing places on the object, centred between the closing
       fingers; same axes as j2s6s300_end_effector (z along the approach). -->
  <joint name="hand_tool_joint" type="fixed">
    <parent link="j2s6s300_end_effector"/>
    <child link="hand_tool"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <xacro:frame_link name="hand_tool"/>
</robot>
