<!--
  kinova_adapter: the grasp stack's arm interface (arm/joint_velocity_command rad/s,
  arm/follow_joint_trajectory, arm/finger_positions 0..100, /joint_states) on top of the kinova-ros
  driver /<robot_prefix>driver (in/joint_velocity deg/s at 100 Hz, out/joint_state,
  fingers_action/finger_positions 0..6800). The head's joint states (head/joint_states) are merged
  into /joint_states. Included by sim_grasp.launch arm_interface:=kinova; on a robot, start it beside
  kinova_bringup's kinova_robot.launch (README "On a real robot").
  Usage: roslaunch vs_grasping kinova_adapter.launch [robot_prefix:=j2n6s300_]
-->
<launch>
  <arg name="robot_prefix" default="j2s6s300_" doc="kinova-ros robot type + '_' (j2s6s300_, j2n6s300_): the driver's joint names and namespace"/>
  <arg name="driver_namespace" default="" doc="the driver's namespace; empty = /(robot_prefix)driver, as kinova_robot.launch names it"/>
  <arg name="extra_joint_states" default="head/joint_states" doc="other drivers' joint states merged into /joint_states (the head); empty = none"/>

  <!-- respawned: while it is gone no velocity reaches the driver (the arm stops within one
       10 ms cycle) and a running trajectory or finger goal ends for grasp_manager as SERVER_LOST -->
  <node name="kinova_adapter" pkg="vs_grasping" type="kinova_adapter" output="screen"
        respawn="true" respawn_delay="1">
    <param name="robot_prefix" value="$(arg robot_prefix)"/>
    <param name="driver_namespace" value="$(arg driver_namespace)"/>
    <param name="extra_joint_states" value="$(arg extra_joint_states)"/>
  </node>
</launch>
