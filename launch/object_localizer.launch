<!--
  The object localizer: object_localizer (YOLO-family detector with ONNX Runtime + registered depth
  -> the object point g in the camera optical frame: object_localizer/detection,
  object_localizer/target_point, tf target_object). Needs an RGB-D camera, e.g. sim.launch.
  Choose the class at start with target_class:=bottle or at run time:
    rostopic pub -1 object_localizer/target_class std_msgs/String bottle
  Usage: roslaunch vs_grasping object_localizer.launch [target_class:=cup] [target_tracking:=true] [camera_ns:=head_camera]
-->
<launch>
  <arg name="config" default="$(find vs_grasping)/config/object_localizer.yaml" doc="localizer settings (units in the file)"/>
  <arg name="target_class" default="" doc="COCO class to localize at start; empty = wait for object_localizer/target_class"/>
  <arg name="target_tracking" default="false" doc="keep measuring g while the hand approaches (hand region masked, outliers gated)"/>
  <arg name="debug_image" default="false" doc="publish object_localizer/debug_image"/>
  <arg name="camera_ns" default="camera" doc="namespace of the RGB-D camera's topics (rgb/image_raw, rgb/camera_info, depth_registered/*)"/>

  <!-- respawned: it holds only the requested class, which grasp_manager re-sends (latched) -->
  <node name="object_localizer" pkg="vs_grasping" type="object_localizer" output="screen"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg config)"/>
    <param name="target_class" value="$(arg target_class)"/>
    <param name="target_tracking" value="$(arg target_tracking)"/>
    <param name="publish_debug_image" value="$(arg debug_image)"/>
    <remap from="camera/rgb/image_raw" to="$(arg camera_ns)/rgb/image_raw"/>
    <remap from="camera/rgb/camera_info" to="$(arg camera_ns)/rgb/camera_info"/>
    <remap from="camera/depth_registered/image_raw" to="$(arg camera_ns)/depth_registered/image_raw"/>
  </node>
</launch>
