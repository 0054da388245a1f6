<!--
  The simulated robot behind the kinova-ros interface: pybullet_bridge with its arm interface and
  /joint_states moved under sim/ (sim/arm/*, /sim/joint_states), fake_kinova_driver as
  /<robot_prefix>driver (kinova-ros's topics, actions, units and 100 Hz streaming behaviour on top
  of it, plus head/joint_states), and robot_state_publisher on /joint_states (which the
  kinova_adapter publishes: kinova_adapter.launch). The bridge's node block mirrors sim.launch's
  (test_kinova_launch.py checks that they stay the same); its camera, head and sim/* services keep
  their names.
  Usage: roslaunch vs_grasping sim_kinova.launch [gui:=true] [status_interval:=0.01]
         (then kinova_adapter.launch, or talk kinova-ros to /j2s6s300_driver directly)
-->
<launch>
  <arg name="gui" default="false" doc="open the PyBullet window"/>
  <arg name="rviz" default="false" doc="start RViz with config/sim.rviz"/>
  <arg name="arm_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad) added to the believed arm mount, base_link axes"/>
  <arg name="camera_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad) added to the believed camera mount, head axes"/>
  <arg name="arm_mount_correction" default="" doc="a calibrate_arm_mount --out YAML whose arm_mount_correction the believed model takes (in front of arm_mount_error); empty = none"/>
  <arg name="real_time_factor" default="1.0" doc="sim time per wall time; 0 = as fast as possible"/>
  <arg name="renderer" default="auto" doc="auto (EGL if available) | egl | tiny"/>
  <arg name="camera_width" default="640" doc="px"/>
  <arg name="camera_height" default="480" doc="px"/>
  <arg name="initial_pose" default="resting" doc="named arm pose at start (config/arm_poses.yaml)"/>
  <arg name="table_height" default="0.74" doc="m, table top at start, 0.55-0.90 (sim/reset changes it)"/>
  <arg name="table_width" default="1.20" doc="m, along base_link y, 0.60-2.00"/>
  <arg name="table_depth" default="0.80" doc="m, along base_link x, 0.50-1.50"/>
  <arg name="bridge_respawn" default="true" doc="restart a dead simulator (its clock resumes; objects must be spawned again)"/>
  <arg name="robot_prefix" default="j2s6s300_" doc="kinova-ros robot type + '_' the fake driver pretends to be (node /(robot_prefix)driver)"/>
  <arg name="status_interval" default="0.01" doc="s between the fake driver's out/joint_state messages (kinova_robot.launch's feedback_publish_rate; the driver's default 0.1 is too slow for the servo)"/>

  <param name="/use_sim_time" value="true"/>
  <param name="robot_description"
         command="rosrun vs_grasping robot_description arm_mount_error:='$(arg arm_mount_error)' camera_mount_error:='$(arg camera_mount_error)' arm_mount_correction:='$(arg arm_mount_correction)'"/>

  <!-- not required (while it is down the stack reports a dead simulator: every node's
       /diagnostics "clock" ERROR); respawned (bridge_respawn) with its sim time resumed from its
       own checkpoint (~state/clock, dropped at a fresh launch by clear_params), so the running
       nodes' ROS time never runs back; the new scene has no objects -->
  <node name="pybullet_bridge" pkg="vs_grasping" type="pybullet_bridge" output="screen"
        clear_params="true" respawn="$(arg bridge_respawn)" respawn_delay="1">
    <param name="gui" value="$(arg gui)"/>
    <param name="renderer" value="$(arg renderer)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="camera_width" value="$(arg camera_width)"/>
    <param name="camera_height" value="$(arg camera_height)"/>
    <param name="initial_pose" value="$(arg initial_pose)"/>
    <param name="table_height" value="$(arg table_height)"/>
    <param name="table_width" value="$(arg table_width)"/>
    <param name="table_depth" value="$(arg table_depth)"/>
    <rosparam command="load" file="$(find vs_grasping)/config/sim.yaml"/>
    <!-- the arm's interface goes to the fake driver only -->
    <remap from="/joint_states" to="/sim/joint_states"/>
    <remap from="arm/joint_velocity_command" to="sim/arm/joint_velocity_command"/>
    <remap from="arm/follow_joint_trajectory/goal" to="sim/arm/follow_joint_trajectory/goal"/>
    <remap from="arm/follow_joint_trajectory/cancel" to="sim/arm/follow_joint_trajectory/cancel"/>
    <remap from="arm/follow_joint_trajectory/status" to="sim/arm/follow_joint_trajectory/status"/>
    <remap from="arm/follow_joint_trajectory/feedback" to="sim/arm/follow_joint_trajectory/feedback"/>
    <remap from="arm/follow_joint_trajectory/result" to="sim/arm/follow_joint_trajectory/result"/>
    <remap from="arm/finger_positions/goal" to="sim/arm/finger_positions/goal"/>
    <remap from="arm/finger_positions/cancel" to="sim/arm/finger_positions/cancel"/>
    <remap from="arm/finger_positions/status" to="sim/arm/finger_positions/status"/>
    <remap from="arm/finger_positions/feedback" to="sim/arm/finger_positions/feedback"/>
    <remap from="arm/finger_positions/result" to="sim/arm/finger_positions/result"/>
  </node>

  <!-- respawned: it holds no state but the queued commands, which stop with it (the arm stops) -->
  <node name="$(arg robot_prefix)driver" pkg="vs_grasping" type="fake_kinova_driver" output="screen"
        respawn="true" respawn_delay="1">
    <param name="robot_prefix" value="$(arg robot_prefix)"/>
    <param name="status_interval_seconds" value="$(arg status_interval)"/>
  </node>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        respawn="true" respawn_delay="1">
    <param name="publish_frequency" value="100.0"/>
  </node>

  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz" args="-d $(find vs_grasping)/config/sim.rviz"/>
</launch>
