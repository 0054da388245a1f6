<!--
  The real robot: robot_description (urdf/mbot_kinova.urdf.xacro with the measured mount
  corrections), robot_state_publisher on /joint_states, the kinova-ros driver node
  /<robot_type>_driver (kinova_driver, publishing out/joint_state at 100 Hz), kinova_adapter
  (kinova_adapter.launch: the stack's arm interface on the driver, /joint_states merged with the
  head's head/joint_states), the head camera's driver chosen by `camera`, and the grasp stack
  (grasp_stack.launch). The head is the team's own: it must take head/pan_command
  (std_msgs/Float64, rad, within +/-1.5, as pybullet_bridge does) and publish head/joint_states
  (sensor_msgs/JointState with head_pan_joint, rad). README "On a real robot".
  Usage: roslaunch vs_grasping robot_kinova.launch [kinova_robot_type:=j2n6s300] [camera:=astra|realsense]
         [arm_mount_correction:=calibration.yaml] [kinova_serial:=PJ00000001030703130] [rviz:=true]
         rosservice call /grasp_object "object_class: 'bottle'"
-->
<launch>
  <arg name="kinova_robot_type" default="j2s6s300" doc="kinova-ros robot type (6-DoF, 3 fingers): j2s6s300, j2n6s300"/>
  <arg name="kinova_serial" default="not_set" doc="the arm's serial number when several are connected (kinova-ros serial_number)"/>
  <arg name="kinova_connection" default="USB" doc="USB | Ethernet (kinova-ros connection_type; Ethernet needs kinova-ros's ethernet parameters)"/>
  <arg name="start_driver" default="true" doc="false: the kinova-ros driver is started elsewhere (its out/joint_state must come at 100 Hz)"/>
  <arg name="camera" default="openni2" doc="openni2 | astra | realsense | none: the head camera's driver (namespace camera, registered / aligned depth, frames from the URDF: publish_tf false)"/>
  <arg name="arm_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad): the measured arm mount minus the xacro's (calibrate_arm_mount's estimate)"/>
  <arg name="camera_frame" default="camera_rgb_optical_frame" doc="the head camera's optical frame as the URDF names it (a link below head_pan_joint): the grasp stack's camera frame (grasp_stack.launch camera_frame)"/>
  <arg name="camera_mount_error" default="0 0 0 0 0 0" doc="'x y z roll pitch yaw' (m, rad): the measured camera mount minus the xacro's"/>
  <arg name="arm_mount_correction" default="" doc="a calibrate_arm_mount --out YAML whose arm_mount_correction the believed model takes (in front of arm_mount_error); empty = none"/>
  <arg name="visual_feedback" default="true" doc="false = the reference's open-loop baseline"/>
  <arg name="base_motion" default="false" doc="true: move the mobile base through the team's move_base (its action server must run, goals in base_link) when the object is out of the arm's reach"/>
  <arg name="log_dir" default="~/.ros/vs_grasping/episodes" doc="episode logs and plots; empty = none"/>
  <arg name="rviz" default="false" doc="RViz with the stack's view (config/grasp_stack.rviz)"/>
  <!-- any other camera stops the launch here (KeyError naming it) -->
  <arg name="camera_is_known" value="$(eval {'openni2': 1, 'astra': 1, 'realsense': 1, 'none': 1}[camera])" doc="a check, not an argument"/>

  <param name="/use_sim_time" value="false"/>
  <param name="robot_description"
         command="rosrun vs_grasping robot_description arm_mount_error:='$(arg arm_mount_error)' camera_mount_error:='$(arg camera_mount_error)' arm_mount_correction:='$(arg arm_mount_correction)'"/>

  <!-- kinova_bringup's kinova_robot.launch would load its own robot_description over ours (or,
       with use_urdf false, publish the arm's tf itself): the driver node alone, as it starts it -->
  <node if="$(arg start_driver)" name="$(arg kinova_robot_type)_driver" pkg="kinova_driver"
        type="kinova_arm_driver" output="screen" cwd="node" args="$(arg kinova_robot_type)">
    <param name="serial_number" value="$(arg kinova_serial)"/>
    <param name="robot_name" value="$(arg kinova_robot_type)"/>
    <param name="robot_type" value="$(arg kinova_robot_type)"/>
    <param name="use_jaco_v1_fingers" value="false"/>
    <param name="connection_type" value="$(arg kinova_connection)"/>
    <param name="status_interval_seconds" value="0.01"/>   <!-- s: 100 Hz joint states for the servo -->
    <param name="jointSpeedLimitParameter1" value="10.0"/>   <!-- deg/s, its joint_angles action, joints 1-3 -->
    <param name="jointSpeedLimitParameter2" value="20.0"/>   <!-- deg/s, joints 4-6 -->
  </node>

  <include file="$(find vs_grasping)/launch/kinova_adapter.launch">
    <arg name="robot_prefix" value="$(arg kinova_robot_type)_"/>
  </include>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        respawn="true" respawn_delay="1">
    <param name="publish_frequency" value="100.0"/>
  </node>

  <!-- the stack reads camera/rgb/image_raw, camera/depth_registered/image_raw (+ camera_info) in
       the frame camera_rgb_optical_frame, which the URDF places: the drivers publish no tf -->
  <include if="$(eval camera == 'openni2')" file="$(find openni2_launch)/launch/openni2.launch">
    <arg name="camera" value="camera"/>
    <arg name="depth_registration" value="true"/>
    <arg name="publish_tf" value="false"/>
  </include>
  <include if="$(eval camera == 'astra')" file="$(find astra_launch)/launch/astra.launch">
    <arg name="camera" value="camera"/>
    <arg name="depth_registration" value="true"/>
    <arg name="publish_tf" value="false"/>
  </include>
  <!-- realsense2_camera (D400): colour + depth aligned to it (16UC1, mm) under the stack's topic
       names; its optical frame is the URDF's camera_rgb_optical_frame under the driver's name -->
  <group if="$(eval camera == 'realsense')">
    <remap from="/camera/color/image_raw" to="/camera/rgb/image_raw"/>
    <remap from="/camera/color/camera_info" to="/camera/rgb/camera_info"/>
    <remap from="/camera/aligned_depth_to_color/image_raw" to="/camera/depth_registered/image_raw"/>
    <remap from="/camera/aligned_depth_to_color/camera_info" to="/camera/depth_registered/camera_info"/>
    <include file="$(find realsense2_camera)/launch/rs_camera.launch">
      <arg name="camera" value="camera"/>
      <arg name="align_depth" value="true"/>
      <arg name="publish_tf" value="false"/>
      <arg name="color_width" value="640"/>
      <arg name="color_height" value="480"/>
      <arg name="color_fps" value="30"/>
    </include>
    <node name="realsense_optical_frame" pkg="tf2_ros" type="static_transform_publisher"
          args="0 0 0 0 0 0 camera_rgb_optical_frame camera_color_optical_frame"/>
  </group>

  <include file="$(find vs_grasping)/launch/grasp_stack.launch">
    <arg name="visual_feedback" value="$(arg visual_feedback)"/>
    <arg name="base_motion" value="$(arg base_motion)"/>
    <arg name="log_dir" value="$(arg log_dir)"/>
    <arg name="rviz" value="$(arg rviz)"/>
    <arg name="camera_frame" value="$(arg camera_frame)"/>
  </include>
</launch>
