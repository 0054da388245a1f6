<?xml version="1.0"?>
<package format="3">
  <name>kinova_msgs</name>
  <version>0.0.1</version>
  <description>Test-only subset of kinova-ros's kinova_msgs (JointVelocity, JointAngles,
    FingerPosition, the SetFingersPosition and ArmJointAngles actions), written field for field
    from the driver's public interface so that vs_grasping's kinova adapter can be built and
    tested without the Kinova driver. Not for release: on a robot, use kinova-ros's own.</description>
  <maintainer email="maintainers@vs-grasping.invalid">vs_grasping maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>actionlib_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
