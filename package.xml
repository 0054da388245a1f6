<?xml version="1.0"?>
<package format="3">
  <name>vs_grasping</name>
  <version>0.1.0</version>
  <description>Grasping household objects with a Kinova j2s6s300 arm on an MBot-like service robot by
    eye-to-hand position-based visual servoing: a YOLO-family detector plus depth gives the object
    point, wrist AprilTags give the hand point, both in the head camera's frame, so arm and camera
    calibration errors cancel. Includes a PyBullet simulation of the robot.</description>
  <maintainer email="maintainers@vs-grasping.invalid">vs_grasping maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>

  <depend>roscpp</depend>
  <depend>xmlrpcpp</depend>   <!-- servo_node reads list parameters as XmlRpcValue -->
  <depend>rospy</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>actionlib</depend>
  <depend>actionlib_msgs</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>diagnostic_updater</depend>   <!-- every node's /diagnostics (C++ and Python) -->
  <depend>diagnostic_msgs</depend>
  <exec_depend>nav_msgs</exec_depend>         <!-- pybullet_bridge: odom -->
  <exec_depend>move_base_msgs</exec_depend>   <!-- pybullet_bridge: the move_base action -->
  <!-- rosdep keys as rosdistro noetic has them (rosdep/base.yaml, python.yaml, noetic packages):
       KDL is liborocos-kdl-dev (no orocos_kdl key on Noetic); the servo core parses URDF with
       urdfdom directly. The Python OctoMap (octomap-python) and OMPL bindings have no rosdep key:
       README "Ubuntu 20.04 + ROS Noetic". -->
  <depend>liborocos-kdl-dev</depend>
  <depend>kdl_parser</depend>
  <depend>liburdfdom-dev</depend>
  <depend>visp</depend>
  <depend>eigen</depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>message_filters</exec_depend>   <!-- marker_tracker, object_localizer -->
  <exec_depend>rosgraph</exec_depend>          <!-- benchmark worker: is the master up -->
  <exec_depend>roslaunch</exec_depend>         <!-- benchmark worker: roscore, roslaunch -->
  <exec_depend>python3-rospkg</exec_depend>    <!-- bench_servo -->
  <exec_depend>rviz</exec_depend>
  <exec_depend>xacro</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>image_geometry</exec_depend>
  <exec_depend>cv_bridge</exec_depend>
  <exec_depend>python3-pykdl</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- PyPI through rosdep's pip keys (Focal has no python3-open3d); requirements-noetic.txt pins
       onnxruntime and pybullet to releases with Python 3.8 wheels -->
  <exec_depend>python3-open3d-pip</exec_depend>
  <exec_depend>python3-onnxruntime-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <!-- kinova_adapter, fake_kinova_driver: kinova-ros's messages (built from its noetic-devel
       source beside its driver on a robot; the test workspace builds test/kinova_msgs instead) -->
  <exec_depend>kinova_msgs</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
  <test_depend>python3-pytest</test_depend>
</package>
