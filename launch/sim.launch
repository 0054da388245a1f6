<!--
  The simulated robot only: pybullet_bridge (PyBullet: arm, fingers, head, RGB-D camera, /clock)
  and robot_state_publisher (tf from /joint_states and robot_description); RViz on request.
  The simulator always runs the TRUE robot; robot_description (what the control stack believes)
  carries the calibration errors given here.
  The table (m) is set at start by table_height / table_width / table_depth; sim/reset rebuilds it.
  Usage: roslaunch vs_grasping sim.launch [gui:=true] [rviz:=true] [arm_mount_error:="0 -0.08 0 0 0 0"] [table_height:=0.60]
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
  </node>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        respawn="true" respawn_delay="1">
    <param name="publish_frequency" value="100.0"/>
  </node>

  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz" args="-d $(find vs_grasping)/config/sim.rviz"/>
</launch>
