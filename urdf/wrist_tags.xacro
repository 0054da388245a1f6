<?xml version="1.0"?>
<!--
  Three AprilTag plates (family 36h11, IDs 0, 1, 2) around the Kinova wrist (link_6), 120 deg apart.
  Plate: 0.05 m square; the tag's black square (the AprilTag "size") is tag_size; white margin around.
  Tag frame wrist_tag_N follows the AprilTag/OpenCV convention: z out of the plate (towards a viewer),
  x to the right and y up in the tag image. Tag 0 is the bundle's main tag.
  The visual is a textured quad (models/tag_plate.obj, UVs 0..1); the simulator applies the tag images.
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <!-- Black-square edge length of each tag, m (must match config/wrist_tags.yaml). -->
  <xacro:property name="tag_size" value="0.04"/>
  <xacro:property name="tag_plate_size" value="0.05"/>
  <!-- Radius of the plate surface from the wrist axis and its position along link_6 z, m. -->
  <xacro:property name="tag_radius" value="0.040"/>
  <xacro:property name="tag_z" value="-0.050"/>

  <xacro:macro name="wrist_tag" params="parent id angle">
    <joint name="wrist_tag_${id}_joint" type="fixed">
      <parent link="${parent}"/>
      <child link="wrist_tag_${id}"/>
      <!-- Rz(angle) * Ry(pi/2): plate normal points radially out, x towards the fingers. -->
      <origin xyz="${tag_radius*cos(angle)} ${tag_radius*sin(angle)} ${tag_z}" rpy="0 ${pi/2} ${angle}"/>
    </joint>
    <link name="wrist_tag_${id}">
      <visual>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><mesh filename="package://vs_grasping/models/tag_plate.obj" scale="${tag_plate_size} ${tag_plate_size} 1"/></geometry>
        <material name="tag_white"><color rgba="1 1 1 1"/></material>
      </visual>
      <collision>
        <origin xyz="0 0 -0.002" rpy="0 0 0"/>
        <geometry><box size="${tag_plate_size} ${tag_plate_size} 0.004"/></geometry>
      </collision>
      <inertial>
        <mass value="0.005"/>
        <origin xyz="0 0 0"/>
        <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
      </inertial>
    </link>
  </xacro:macro>

  <xacro:macro name="wrist_tags" params="parent">
    <xacro:wrist_tag parent="${parent}" id="0" angle="0"/>
    <xacro:wrist_tag parent="${parent}" id="1" angle="${2*pi/3}"/>
    <xacro:wrist_tag parent="${parent}" id="2" angle="${-2*pi/3}"/>
  </xacro:macro>
</robot>
