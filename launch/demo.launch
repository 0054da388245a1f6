<!--
  make demo: the simulated robot, headless, through a scripted motion (named poses, fingers,
  head sweep); saves the head camera's image to out_dir and exits.
  Starts: sim.launch (pybullet_bridge, robot_state_publisher) and demo_motion.
  Usage: roslaunch vs_grasping demo.launch out_dir:=/tmp/demo
-->
<launch>
  <arg name="out_dir" default="/tmp/vs_grasping_demo" doc="where the head camera image is written"/>
  <arg name="gui" default="false" doc="open the PyBullet window"/>
  <include file="$(find vs_grasping)/launch/sim.launch">
    <arg name="gui" value="$(arg gui)"/>
  </include>
  <node name="demo_motion" pkg="vs_grasping" type="demo_motion" output="screen" required="true">
    <param name="out_dir" value="$(arg out_dir)"/>
  </node>
</launch>
