<!--
  Scene map and pregrasp planning: octomap_builder (registered depth + tf -> OctoMap, services
  clear/get/save/exclude/enable, occupied voxel markers) and pregrasp_planner (pregrasp choice,
  RRT-Connect against the map, execution through arm/follow_joint_trajectory). Needs a robot (the
  simulator of sim.launch or the real one) publishing depth, camera_info, /joint_states and tf.
  Parameters: config/planning.yaml (units in its comments).
  Usage: roslaunch vs_grasping planning.launch [params:=my_planning.yaml] [camera_ns:=head_camera] [camera_frame:=head_camera_rgb_optical_frame]
         rosservice call /pregrasp_planner/plan "{target: {header: {frame_id: base_link}, point: {x: 0.567, y: -0.1, z: 0.845}}, object_class: bottle, execute: true}"
-->
<launch>
  <arg name="params" default="$(find vs_grasping)/config/planning.yaml" doc="YAML with the octomap, collision, pregrasp, planner and execution sections"/>
  <arg name="octomap_service" default="/octomap_builder/get" doc="map service the planner fetches the OctoMap from"/>
  <arg name="aim_head" default="true" doc="turn the head to the checked pan before moving the arm"/>
  <arg name="camera_ns" default="camera" doc="namespace of the RGB-D camera's topics (rgb/image_raw, rgb/camera_info, depth_registered/*)"/>
  <arg name="camera_frame" default="camera_rgb_optical_frame" doc="the head camera's optical frame (a URDF link below the head pan joint): the planner's tag visibility check"/>
  <arg name="surface_service" default="/octomap_builder/get_support_surface" doc="support surface service the planner asks for the table under the object (empty: the prior pregrasp/table_height)"/>

  <!-- both respawned: the map is rebuilt by every grasp's head sweep; a planner goal whose
       client died is cancelled (its trajectory stopped) -->
  <node name="octomap_builder" pkg="vs_grasping" type="octomap_builder" output="screen"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg params)"/>
    <remap from="camera/depth_registered/image_raw" to="$(arg camera_ns)/depth_registered/image_raw"/>
    <remap from="camera/depth_registered/camera_info" to="$(arg camera_ns)/depth_registered/camera_info"/>
  </node>

  <node name="pregrasp_planner" pkg="vs_grasping" type="pregrasp_planner" output="screen"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg params)"/>
    <param name="octomap_service" value="$(arg octomap_service)"/>
    <param name="aim_head" value="$(arg aim_head)"/>
    <param name="camera_frame" value="$(arg camera_frame)"/>
    <param name="pregrasp/surface_service" value="$(arg surface_service)"/>
    <remap from="camera/rgb/camera_info" to="$(arg camera_ns)/rgb/camera_info"/>
  </node>
</launch>
