<!--
  make demo: the simulated robot and the whole grasp stack, headless (sim_grasp.launch with the
  one-bottle scene config/scenarios/demo.yaml), and demo_grasp, which calls /grasp_object once,
  prints the result and the episode plot's path, writes out_dir/demo_result.json and ends the
  launch (exit status 0 on SUCCESS).
  Usage: roslaunch vs_grasping demo.launch out_dir:=/tmp/demo [object_class:=bottle] [gui:=true]
  (the older scripted motion without the stack: rosrun vs_grasping demo_motion)
-->
<launch>
  <arg name="out_dir" default="/tmp/vs_grasping_demo" doc="where demo_result.json and the episode log/plot are written"/>
  <arg name="gui" default="false" doc="open the PyBullet window"/>
  <arg name="object_class" default="bottle" doc="class to grasp"/>
  <arg name="scenario" default="$(find vs_grasping)/config/scenarios/demo.yaml" doc="scene placed at start"/>
  <include file="$(find vs_grasping)/launch/sim_grasp.launch">
    <arg name="gui" value="$(arg gui)"/>
    <arg name="scenario" value="$(arg scenario)"/>
    <arg name="log_dir" value="$(arg out_dir)/episodes"/>
    <arg name="output" value="log"/>
  </include>
  <node name="demo_grasp" pkg="vs_grasping" type="demo_grasp" output="screen" required="true">
    <param name="out_dir" value="$(arg out_dir)"/>
    <param name="object_class" value="$(arg object_class)"/>
  </node>
</launch>
