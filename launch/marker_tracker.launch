<!--
  The wrist tag bundle tracker: marker_tracker (RGB + registered depth + camera_info in; hand_tool
  pose in the camera optical frame out as marker_tracker/hand_pose, marker_tracker/status and tf
  hand_visual). Needs robot_description (the tag bundle's geometry) and a camera, e.g. sim.launch.
  Usage: roslaunch vs_grasping marker_tracker.launch [debug_image:=true] [use_depth:=false]
-->
<launch>
  <arg name="config" default="$(find vs_grasping)/config/hand_tracker.yaml" doc="tracker settings (units in the file)"/>
  <arg name="use_depth" default="true" doc="use the registered depth image (flip test, range refinement)"/>
  <arg name="debug_image" default="false" doc="publish marker_tracker/debug_image"/>
  <arg name="camera_ns" default="camera" doc="namespace of the RGB-D camera's topics"/>
  <arg name="respawn_delay" default="1" doc="s (wall) before a dead tracker is restarted"/>

  <!-- respawned (stateless): while it is gone the servo's hand pose goes stale (zero command,
       MARKER_LOST) and the grasp's tag recovery waits for it -->
  <node name="marker_tracker" pkg="vs_grasping" type="marker_tracker" output="screen"
        respawn="true" respawn_delay="$(arg respawn_delay)">
    <rosparam command="load" file="$(arg config)"/>
    <param name="use_depth" value="$(arg use_depth)"/>
    <param name="debug_image" value="$(arg debug_image)"/>
    <remap from="camera/rgb/image_raw" to="$(arg camera_ns)/rgb/image_raw"/>
    <remap from="camera/rgb/camera_info" to="$(arg camera_ns)/rgb/camera_info"/>
    <remap from="camera/depth_registered/image_raw" to="$(arg camera_ns)/depth_registered/image_raw"/>
  </node>
</launch>
