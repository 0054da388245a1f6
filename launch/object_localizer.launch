<!--
  The object localizer: object_localizer (YOLO-family detector with ONNX Runtime + registered depth
  -> the object point g in the camera optical frame: object_localizer/detection,
  object_localizer/target_point, tf target_object). Needs an RGB-D camera, e.g. sim.launch.
  Choose the class at start with target_class:=bottle or at run time:
    rostopic pub -1 object_localizer/target_class std_msgs/String bottle
  Usage: roslaunch vs_grasping object_localizer.launch [target_class:=cup] [target_tracking:=true]
-->
<launch>
  <arg name="config" default="$(find vs_grasping)/config/object_localizer.yaml" doc="localizer settings (units in the file)"/>
  <arg name="target_class" default="" doc="COCO class to localize at start; empty = wait for object_localizer/target_class"/>
  <arg name="target_tracking" default="false" doc="keep measuring g while the hand approaches (hand region masked, outliers gated)"/>
  <arg name="debug_image" default="false" doc="publish object_localizer/debug_image"/>

  <!-- respawned: it holds only the requested class, which grasp_manager re-sends (latched) -->
  <node name="object_localizer" pkg="vs_grasping" type="object_localizer" output="screen"
        respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg config)"/>
    <param name="target_class" value="$(arg target_class)"/>
    <param name="target_tracking" value="$(arg target_tracking)"/>
    <param name="publish_debug_image" value="$(arg debug_image)"/>
  </node>
</launch>
