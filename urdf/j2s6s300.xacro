<?xml version="1.0"?>
<!--
  Kinova Gen2 j2s6s300 (Jaco 2, 6 DoF, spherical wrist, 3 fingers), kinematics after the published
  kinova_description: joint origins in metres and rpy, limits in rad, speeds in rad/s.
  Visuals and collisions are simple primitives written for this package (no meshes are copied).
  Frames: j2s6s300_link_base (arm root, frame 0) -> link_1..link_6 -> j2s6s300_end_effector.
  The hand points along -z of link_6 (= +z of j2s6s300_end_effector).
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="arm_pi" value="3.14159265358979"/>
  <!-- Max joint speed: 36 deg/s for j1..j3, 48 deg/s for j4..j6 (Kinova spec). -->
  <xacro:property name="speed_big" value="${36.0 * arm_pi / 180.0}"/>
  <xacro:property name="speed_small" value="${48.0 * arm_pi / 180.0}"/>
  <xacro:property name="arm_color" value="0.15 0.15 0.17 1"/>

  <xacro:macro name="arm_inertial" params="mass">
    <inertial>
      <mass value="${mass}"/>
      <origin xyz="0 0 0"/>
      <inertia ixx="${0.002*mass}" ixy="0" ixz="0" iyy="${0.002*mass}" iyz="0" izz="${0.002*mass}"/>
    </inertial>
  </xacro:macro>

  <!-- A cylinder of radius r and length l centred at xyz, its axis rotated by rpy. -->
  <xacro:macro name="arm_cylinder" params="r l xyz rpy">
    <visual>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <geometry><cylinder radius="${r}" length="${l}"/></geometry>
      <material name="arm_dark"><color rgba="${arm_color}"/></material>
    </visual>
    <collision>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <geometry><cylinder radius="${r}" length="${l}"/></geometry>
    </collision>
  </xacro:macro>

  <xacro:macro name="kinova_finger" params="prefix n xyz rpy">
    <link name="${prefix}link_finger_${n}">
      <visual>
        <origin xyz="0.022 0 0" rpy="0 0 0"/>
        <geometry><box size="0.044 0.012 0.018"/></geometry>
        <material name="finger_grey"><color rgba="0.35 0.35 0.38 1"/></material>
      </visual>
      <collision>
        <origin xyz="0.022 0 0" rpy="0 0 0"/>
        <geometry><box size="0.044 0.012 0.018"/></geometry>
      </collision>
      <xacro:arm_inertial mass="0.01"/>
    </link>
    <joint name="${prefix}joint_finger_${n}" type="revolute">
      <parent link="${prefix}link_6"/>
      <child link="${prefix}link_finger_${n}"/>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <axis xyz="0 0 1"/>
      <limit lower="0" upper="1.51" effort="2" velocity="1"/>
    </joint>
    <link name="${prefix}link_finger_tip_${n}">
      <visual>
        <origin xyz="0.02 0 0" rpy="0 0 0"/>
        <geometry><box size="0.04 0.010 0.018"/></geometry>
        <material name="finger_pad"><color rgba="0.1 0.1 0.1 1"/></material>
      </visual>
      <collision>
        <origin xyz="0.02 0 0" rpy="0 0 0"/>
        <geometry><box size="0.04 0.010 0.018"/></geometry>
      </collision>
      <xacro:arm_inertial mass="0.01"/>
    </link>
    <joint name="${prefix}joint_finger_tip_${n}" type="revolute">
      <parent link="${prefix}link_finger_${n}"/>
      <child link="${prefix}link_finger_tip_${n}"/>
      <origin xyz="0.044 -0.003 0" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="0" upper="2" effort="2" velocity="1"/>
    </joint>
  </xacro:macro>

  <xacro:macro name="j2s6s300" params="parent prefix:=j2s6s300_ *origin">
    <joint name="${prefix}joint_base" type="fixed">
      <parent link="${parent}"/>
      <child link="${prefix}link_base"/>
      <xacro:insert_block name="origin"/>
    </joint>

    <link name="${prefix}link_base">
      <xacro:arm_cylinder r="0.045" l="0.15" xyz="0 0 0.075" rpy="0 0 0"/>
      <xacro:arm_inertial mass="0.46"/>
    </link>

    <joint name="${prefix}joint_1" type="continuous">
      <parent link="${prefix}link_base"/>
      <child link="${prefix}link_1"/>
      <origin xyz="0 0 0.15675" rpy="0 ${arm_pi} 0"/>
      <axis xyz="0 0 1"/>
      <limit effort="40" velocity="${speed_big}"/>
    </joint>
    <link name="${prefix}link_1">
      <xacro:arm_cylinder r="0.045" l="0.10" xyz="0 0 -0.06" rpy="0 0 0"/>
      <xacro:arm_inertial mass="0.75"/>
    </link>

    <joint name="${prefix}joint_2" type="revolute">
      <parent link="${prefix}link_1"/>
      <child link="${prefix}link_2"/>
      <origin xyz="0 0.0016 -0.11875" rpy="${-arm_pi/2} 0 ${arm_pi}"/>
      <axis xyz="0 0 1"/>
      <limit lower="${47*arm_pi/180}" upper="${313*arm_pi/180}" effort="80" velocity="${speed_big}"/>
    </joint>
    <link name="${prefix}link_2">
      <!-- upper arm: 0.41 m along -y of link_2 -->
      <xacro:arm_cylinder r="0.042" l="0.41" xyz="0 -0.205 0" rpy="${arm_pi/2} 0 0"/>
      <xacro:arm_inertial mass="0.99"/>
    </link>

    <joint name="${prefix}joint_3" type="revolute">
      <parent link="${prefix}link_2"/>
      <child link="${prefix}link_3"/>
      <origin xyz="0 -0.410 0" rpy="0 ${arm_pi} 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="${19*arm_pi/180}" upper="${341*arm_pi/180}" effort="40" velocity="${speed_big}"/>
    </joint>
    <link name="${prefix}link_3">
      <!-- forearm: 0.2073 m along +y of link_3 -->
      <xacro:arm_cylinder r="0.038" l="0.19" xyz="0 0.105 -0.006" rpy="${arm_pi/2} 0 0"/>
      <xacro:arm_inertial mass="0.6"/>
    </link>

    <joint name="${prefix}joint_4" type="continuous">
      <parent link="${prefix}link_3"/>
      <child link="${prefix}link_4"/>
      <origin xyz="0 0.2073 -0.0114" rpy="${-arm_pi/2} 0 ${arm_pi}"/>
      <axis xyz="0 0 1"/>
      <limit effort="20" velocity="${speed_small}"/>
    </joint>
    <link name="${prefix}link_4">
      <xacro:arm_cylinder r="0.033" l="0.08" xyz="0 0 -0.05" rpy="0 0 0"/>
      <xacro:arm_inertial mass="0.43"/>
    </link>

    <joint name="${prefix}joint_5" type="revolute">
      <parent link="${prefix}link_4"/>
      <child link="${prefix}link_5"/>
      <origin xyz="0 0 -0.10375" rpy="${arm_pi/2} 0 ${arm_pi}"/>
      <axis xyz="0 0 1"/>
      <limit lower="${30*arm_pi/180}" upper="${330*arm_pi/180}" effort="20" velocity="${speed_small}"/>
    </joint>
    <link name="${prefix}link_5">
      <xacro:arm_cylinder r="0.033" l="0.08" xyz="0 0.05 0" rpy="${arm_pi/2} 0 0"/>
      <xacro:arm_inertial mass="0.43"/>
    </link>

    <joint name="${prefix}joint_6" type="continuous">
      <parent link="${prefix}link_5"/>
      <child link="${prefix}link_6"/>
      <origin xyz="0 0.10375 0" rpy="${-arm_pi/2} 0 ${arm_pi}"/>
      <axis xyz="0 0 1"/>
      <limit effort="20" velocity="${speed_small}"/>
    </joint>
    <link name="${prefix}link_6">
      <!-- wrist housing and the hand's palm ring; the hand points along -z -->
      <xacro:arm_cylinder r="0.036" l="0.10" xyz="0 0 -0.055" rpy="0 0 0"/>
      <xacro:arm_inertial mass="0.73"/>
    </link>

    <joint name="${prefix}joint_end_effector" type="fixed">
      <parent link="${prefix}link_6"/>
      <child link="${prefix}end_effector"/>
      <origin xyz="0 0 -0.160" rpy="${arm_pi} 0 ${arm_pi/2}"/>
    </joint>
    <link name="${prefix}end_effector">
      <inertial>
        <mass value="0.001"/>
        <origin xyz="0 0 0"/>
        <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/>
      </inertial>
    </link>

    <xacro:kinova_finger prefix="${prefix}" n="1" xyz="0.00279 0.03126 -0.11467" rpy="${-arm_pi/2} 0.64826 1.35961"/>
    <xacro:kinova_finger prefix="${prefix}" n="2" xyz="0.02226 -0.02707 -0.11482" rpy="${-arm_pi/2} 0.64826 -1.38614"/>
    <xacro:kinova_finger prefix="${prefix}" n="3" xyz="-0.02226 -0.02707 -0.11482" rpy="${-arm_pi/2} 0.64826 -1.75545"/>
  </xacro:macro>
</robot>
