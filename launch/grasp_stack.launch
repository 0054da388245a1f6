<!--
  The grasp stack without a robot (for the real robot, or inside sim_grasp.launch):
  object_localizer (detector + depth -> g), marker_tracker (wrist tags -> h), octomap_builder +
  pregrasp_planner (planning.launch), servo_node (servo.launch, goal = grasp_manager/servo_target)
  and grasp_manager (/grasp_object service, /grasp action, grasp_manager/state).
  Needs: robot_description, /joint_states + tf (robot_state_publisher), the RGB-D camera topics,
  the arm's interfaces (arm/follow_joint_trajectory, arm/finger_positions,
  arm/joint_velocity_command) and head/pan_command.
  Usage: roslaunch vs_grasping grasp_stack.launch [visual_feedback:=false] [target_tracking:=true] [rviz:=true]
         rosservice call /grasp_object "object_class: 'bottle'"
-->
<launch>
  <arg name="target_tracking" default="false" doc="keep measuring g while the hand approaches (false: lock g near the hand, as the reference)"/>
  <arg name="stopping_distance" default="0.005" doc="m, servo success threshold |h - g| (the reference: 0.01; 0.005 keeps objects centred between the fingers)"/>
  <arg name="servo_gain" default="" doc="servo gain k, 1/s; empty = config/servo.yaml's"/>
  <arg name="visual_feedback" default="true" doc="false = the reference's open-loop baseline (no servo)"/>
  <arg name="use_rotation" default="true" doc="servo the hand orientation too (6-DoF PBVS)"/>
  <arg name="online_correction" default="true" doc="with visual_feedback: correct the arm's believed pose from the wrist tags for the rest of each episode (config/grasp.yaml online_correction)"/>
  <arg name="base_motion" default="true" doc="a pregrasp out of reach from where the robot stands moves the mobile base through the move_base action (config/grasp.yaml base_motion); false: a fixed base"/>
  <arg name="log_dir" default="~/.ros/vs_grasping/episodes" doc="episode logs and plots; empty = none"/>
  <arg name="grasp_config" default="$(find vs_grasping)/config/grasp.yaml" doc="grasp_manager parameters"/>
  <arg name="output" default="screen" doc="screen | log, for the perception and servo nodes"/>
  <arg name="camera_ns" default="camera" doc="namespace of the RGB-D camera's topics (rgb/image_raw, rgb/camera_info, depth_registered/*)"/>
  <arg name="camera_frame" default="camera_rgb_optical_frame" doc="the camera's optical frame (a URDF link below the head pan joint): grasp_manager's servo target frame and head model, the planner's tag visibility check (the perception nodes take the images' frame_id)"/>
  <arg name="tracker_respawn_delay" default="1" doc="s (wall) before a dead marker_tracker is restarted"/>
  <arg name="rviz" default="false" doc="RViz with config/grasp_stack.rviz (robot, OctoMap, table plane, g, h, servo target, debug images, state), the debug images on"/>

  <include file="$(find vs_grasping)/launch/object_localizer.launch">
    <arg name="target_tracking" value="$(arg target_tracking)"/>
    <arg name="debug_image" value="$(arg rviz)"/>
    <arg name="camera_ns" value="$(arg camera_ns)"/>
  </include>
  <include file="$(find vs_grasping)/launch/marker_tracker.launch">
    <arg name="respawn_delay" value="$(arg tracker_respawn_delay)"/>
    <arg name="debug_image" value="$(arg rviz)"/>
    <arg name="camera_ns" value="$(arg camera_ns)"/>
  </include>
  <include file="$(find vs_grasping)/launch/planning.launch">
    <arg name="camera_ns" value="$(arg camera_ns)"/>
    <arg name="camera_frame" value="$(arg camera_frame)"/>
  </include>
  <include file="$(find vs_grasping)/launch/servo.launch">
    <arg name="camera_frame" value="$(arg camera_frame)"/>
    <arg name="target_topic" value="grasp_manager/servo_target"/>
    <arg name="servo_gain" value="$(arg servo_gain)"/>
    <arg name="stopping_distance" value="$(arg stopping_distance)"/>
    <arg name="output" value="$(arg output)"/>
  </include>

  <!-- respawned: the trajectory and finger goals of a grasp_manager that died are cancelled by
       their servers (the client is gone), and the restarted one serves the next request -->
  <node name="grasp_manager" pkg="vs_grasping" type="grasp_manager" output="screen"
        respawn="true" respawn_delay="2">
    <rosparam command="load" file="$(arg grasp_config)"/>
    <param name="visual_feedback" value="$(arg visual_feedback)"/>
    <param name="use_rotation" value="$(arg use_rotation)"/>
    <param name="online_correction" value="$(arg online_correction)"/>
    <param name="base_motion" value="$(arg base_motion)"/>
    <param name="target_tracking" value="$(arg target_tracking)"/>
    <param name="stopping_distance" value="$(arg stopping_distance)"/>
    <param name="log_dir" value="$(arg log_dir)"/>
    <param name="camera_frame" value="$(arg camera_frame)"/>
    <!-- each grasp runs on its own thread (service call or action goal), and glibc gives each
         thread's allocations their own malloc arena: memory freed there stayed in the RSS (the
         soak's climb over the first 10-16 grasps, README "Soak"); two arenas bound it -->
    <env name="MALLOC_ARENA_MAX" value="2"/>
  </node>

  <group if="$(arg rviz)">
    <node name="grasp_state_marker" pkg="vs_grasping" type="grasp_state_marker"/>
    <node name="rviz" pkg="rviz" type="rviz" args="-d $(find vs_grasping)/config/grasp_stack.rviz"/>
  </group>
</launch>
