<!--
  The simulated robot (sim.launch) plus the whole grasp stack (grasp_stack.launch); optionally a
  scene from a scenario YAML placed on the table at start (its first trial and distractors).
  Calibration errors go into the model the stack believes (robot_description), never into the
  simulated truth.
  Usage: roslaunch vs_grasping sim_grasp.launch [scenario:=$(rospack find vs_grasping)/config/scenarios/smoke.yaml]
                   [arm_mount_error:="0 -0.08 0 0 0 0"] [visual_feedback:=false] [gui:=true] [rviz:=true]
                   [arm_interface:=kinova]   (the arm through kinova_adapter + fake_kinova_driver)
         rosservice call /grasp_object "object_class: 'bottle'"
-->
<launch>
  <arg name="gui" default="false" doc="open the PyBullet window"/>
  <arg name="rviz" default="false" doc="start RViz with the grasp stack's view (config/grasp_stack.rviz)"/>
  <arg name="scenario" default="" doc="scenario YAML whose first trial (+ distractors) is placed at start; empty = empty table"/>
  <arg name="target_tracking" default="false" doc="keep measuring g while the hand approaches"/>
  <arg name="stopping_distance" default="0.005" doc="m, servo success threshold |h - g| (the reference: 0.01; 0.005 keeps objects centred between the fingers)"/>
  <arg name="servo_gain" default="" doc="servo gain k, 1/s; empty = config/servo.yaml's"/>
  <arg name="arm_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad) added to the believed arm mount"/>
  <arg name="camera_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad) added to the believed camera mount"/>
  <arg name="arm_mount_correction" default="" doc="a calibrate_arm_mount --out YAML whose arm_mount_correction the believed model takes (in front of arm_mount_error); empty = none"/>
  <arg name="visual_feedback" default="true" doc="false = the reference's open-loop baseline"/>
  <arg name="use_rotation" default="true" doc="servo the hand orientation too"/>
  <arg name="online_correction" default="true" doc="with visual_feedback: the online arm correction from the wrist tags"/>
  <arg name="base_motion" default="true" doc="the simulated mobile base moves when the object is out of reach from where it stands (REPOSITION_BASE); false: a fixed base"/>
  <arg name="real_time_factor" default="1.0" doc="sim time per wall time; 0 = as fast as possible"/>
  <arg name="log_dir" default="~/.ros/vs_grasping/episodes" doc="episode logs and plots; empty = none"/>
  <arg name="output" default="screen" doc="screen | log, for the perception and servo nodes"/>
  <arg name="tracker_respawn_delay" default="1" doc="s (wall) before a dead marker_tracker is restarted"/>
  <arg name="bridge_respawn" default="true" doc="restart a dead simulator (its clock resumes; objects must be spawned again)"/>

  <arg name="arm_interface" default="sim" doc="sim: the stack talks to pybullet_bridge directly | kinova: through kinova_adapter and fake_kinova_driver (the kinova-ros interface, sim_kinova.launch)"/>

  <include if="$(eval arm_interface == 'sim')" file="$(find vs_grasping)/launch/sim.launch">
    <arg name="gui" value="$(arg gui)"/>
    <arg name="rviz" value="false"/>   <!-- the stack's view below shows the robot too -->
    <arg name="arm_mount_error" value="$(arg arm_mount_error)"/>
    <arg name="camera_mount_error" value="$(arg camera_mount_error)"/>
    <arg name="arm_mount_correction" value="$(arg arm_mount_correction)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="bridge_respawn" value="$(arg bridge_respawn)"/>
  </include>
  <group if="$(eval arm_interface == 'kinova')">
    <include file="$(find vs_grasping)/launch/sim_kinova.launch">
      <arg name="gui" value="$(arg gui)"/>
      <arg name="rviz" value="false"/>   <!-- the stack's view below shows the robot too -->
      <arg name="arm_mount_error" value="$(arg arm_mount_error)"/>
      <arg name="camera_mount_error" value="$(arg camera_mount_error)"/>
      <arg name="arm_mount_correction" value="$(arg arm_mount_correction)"/>
      <arg name="real_time_factor" value="$(arg real_time_factor)"/>
      <arg name="bridge_respawn" value="$(arg bridge_respawn)"/>
    </include>
    <include file="$(find vs_grasping)/launch/kinova_adapter.launch"/>
  </group>
  <!-- any other arm_interface stops the launch here (KeyError naming it) -->
  <arg name="arm_interface_is_sim_or_kinova" value="$(eval {'sim': 1, 'kinova': 1}[arm_interface])" doc="a check, not an argument"/>
  <include file="$(find vs_grasping)/launch/grasp_stack.launch">
    <arg name="target_tracking" value="$(arg target_tracking)"/>
    <arg name="stopping_distance" value="$(arg stopping_distance)"/>
    <arg name="servo_gain" value="$(arg servo_gain)"/>
    <arg name="visual_feedback" value="$(arg visual_feedback)"/>
    <arg name="use_rotation" value="$(arg use_rotation)"/>
    <arg name="online_correction" value="$(arg online_correction)"/>
    <arg name="base_motion" value="$(arg base_motion)"/>
    <arg name="log_dir" value="$(arg log_dir)"/>
    <arg name="output" value="$(arg output)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="tracker_respawn_delay" value="$(arg tracker_respawn_delay)"/>
  </include>
  <node if="$(eval scenario != '')" name="scene_loader" pkg="vs_grasping" type="scene_loader" output="screen">
    <param name="scenario" value="$(arg scenario)"/>
  </node>
</launch>
