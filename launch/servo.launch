<!--
  The visual servo: servo_node (C++, PBVS over the KDL Jacobian) with config/servo.yaml.
  Needs a running robot (sim.launch or the real driver): /joint_states, tf from
  robot_state_publisher, robot_description, and the hand pose / target point in the camera
  optical frame. Commands arm/joint_velocity_command at 100 Hz while a `visual_servo` goal runs;
  publishes servo_status.
  Usage: roslaunch vs_grasping servo.launch [hand_topic:=marker_tracker/hand_pose] [target_topic:=target_point]
         [servo_gain:=3.0] [stopping_distance:=0.01]
         then e.g. rostopic pub /visual_servo/goal vs_grasping/VisualServoActionGoal "{goal: {stopping_distance: 0.01}}"
-->
<launch>
  <arg name="hand_topic" default="marker_tracker/hand_pose" doc="geometry_msgs/PoseStamped: hand_tool in the camera optical frame"/>
  <arg name="target_topic" default="target_point" doc="geometry_msgs/PointStamped: the goal point g in the camera optical frame"/>
  <arg name="config" default="$(find vs_grasping)/config/servo.yaml" doc="parameter file (units on every key)"/>
  <arg name="servo_gain" default="" doc="gain k, 1/s; empty = the config file's (3.0)"/>
  <arg name="stopping_distance" default="" doc="default stopping distance, m; empty = the config file's (0.01)"/>
  <arg name="output" default="screen" doc="screen | log"/>
  <arg name="camera_frame" default="" doc="the camera optical frame required on the hand pose and target; empty = the config file's (camera_rgb_optical_frame)"/>

  <!-- respawned: a crashed servo stops the arm (velocity watchdog), the grasp answers ABORTED,
       and the next grasp finds the servo back without a relaunch -->
  <node name="servo_node" pkg="vs_grasping" type="servo_node" output="$(arg output)"
        respawn="true" respawn_delay="2">
    <rosparam command="load" file="$(arg config)"/>
    <param if="$(eval servo_gain != '')" name="gain" type="double" value="$(arg servo_gain)"/>
    <param if="$(eval stopping_distance != '')" name="stopping_distance" type="double" value="$(arg stopping_distance)"/>
    <param if="$(eval camera_frame != '')" name="camera_frame" value="$(arg camera_frame)"/>
    <remap from="hand_pose" to="$(arg hand_topic)"/>
    <remap from="target_point" to="$(arg target_topic)"/>
  </node>
</launch>
