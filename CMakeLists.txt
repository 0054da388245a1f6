cmake_minimum_required(VERSION 3.10)
project(vs_grasping)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(catkin REQUIRED COMPONENTS
  roscpp rospy std_msgs std_srvs geometry_msgs sensor_msgs trajectory_msgs visualization_msgs
  actionlib actionlib_msgs message_generation)

catkin_python_setup()

# Every .msg, .srv and .action in msg/, srv/ and action/.
add_message_files(DIRECTORY msg)
add_service_files(DIRECTORY srv)
add_action_files(DIRECTORY action)
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs trajectory_msgs actionlib_msgs)

catkin_package(
  INCLUDE_DIRS include
  CATKIN_DEPENDS message_runtime std_msgs geometry_msgs sensor_msgs trajectory_msgs actionlib_msgs)

include_directories(include ${catkin_INCLUDE_DIRS})

# ROS-free C++ servo core (KDL + ViSP) and its gtests.
include(cmake/servo_core.cmake)

# LD_PRELOAD library: roscpp's XML-RPC server on loopback like its TCPROS server (env.sh).
include(cmake/xmlrpc_loopback.cmake)

# Executables that rosrun/roslaunch start (thin wrappers around vs_grasping.nodes / .bench):
# every file in scripts/.
file(GLOB VS_GRASPING_SCRIPTS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS scripts/*)
catkin_install_python(PROGRAMS ${VS_GRASPING_SCRIPTS}
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

# The resources the nodes read (vs_grasping.PACKAGE_ROOT is share/vs_grasping in an install
# space); package.xml is installed by catkin_package.
# The source space links each entry of the checkout (Makefile): install from the checkout itself,
# or install(DIRECTORY) would copy the links.
get_filename_component(VS_GRASPING_CHECKOUT ${CMAKE_CURRENT_SOURCE_DIR}/package.xml REALPATH)
get_filename_component(VS_GRASPING_CHECKOUT ${VS_GRASPING_CHECKOUT} DIRECTORY)
foreach(d launch config urdf models)
  install(DIRECTORY ${VS_GRASPING_CHECKOUT}/${d} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
endforeach()
install(DIRECTORY ${VS_GRASPING_CHECKOUT}/include/ DESTINATION ${CATKIN_GLOBAL_INCLUDE_DESTINATION})
# catkin_package installed package.xml as the source space has it, a link: make it a copy
install(CODE "
  set(_xml \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_SHARE_DESTINATION}/package.xml\")
  file(REMOVE \"\${_xml}\")
  file(COPY \"${VS_GRASPING_CHECKOUT}/package.xml\" DESTINATION \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_SHARE_DESTINATION}\")
")

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB VS_GRASPING_ROSTESTS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS test/ros/*.test)
  foreach(t ${VS_GRASPING_ROSTESTS})
    add_rostest(${t})
  endforeach()
endif()
