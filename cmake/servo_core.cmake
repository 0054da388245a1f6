# The visual servo of vs_grasping:
#  - vs_grasping_servo_core: the ROS-free core (KDL chain + Jacobian, damped SVD pseudo-inverse,
#    PBVS law with ViSP, limits, termination logic) and its gtest test_servo_core;
#  - servo_node (roscpp wiring: topics, tf, the visual_servo action) and bench_servo_core (the
#    C++ half of `rosrun vs_grasping bench_servo`), at the end of this file;
#  - gtest test_servo_status_msg: msg/ServoStatus.msg constants == the C++ StatusCode enum.
#
# Included from the package's CMakeLists.txt after catkin_package() and
# include_directories(include ...). The library links no roscpp: only orocos-kdl, the
# kdl_parser library itself (not kdl_parser_LIBRARIES, which carries urdf/rosconsole/roscpp),
# urdfdom and the ViSP core/vs modules.
#
# Tests: test_servo_core (catkin_add_gtest). The URDFs it uses are generated at build time with
# xacro from urdf/mbot_kinova.urdf.xacro into the build folder (true model + believed models with
# an arm mount error); xacro is searched on PATH (the venv first, as in CI) and in .venv/bin.

get_filename_component(VS_GRASPING_SERVO_ROOT "${CMAKE_CURRENT_LIST_DIR}/.." ABSOLUTE)

find_package(Eigen3 REQUIRED)
find_package(orocos_kdl REQUIRED)
find_package(kdl_parser REQUIRED)
find_package(urdfdom REQUIRED)
find_package(VISP REQUIRED COMPONENTS visp_core visp_vs)
set(VS_GRASPING_SERVO_VISP_INCLUDE_DIRS ${VISP_INCLUDE_DIRS})
set(VS_GRASPING_SERVO_VISP_LIBRARIES ${VISP_LIBRARIES})

find_library(VS_GRASPING_KDL_PARSER_LIBRARY NAMES kdl_parser
  HINTS ${kdl_parser_LIBRARY_DIRS} ${kdl_parser_PREFIX}/lib)
if(NOT VS_GRASPING_KDL_PARSER_LIBRARY)
  message(FATAL_ERROR "servo_core: the kdl_parser library was not found (install libkdl-parser-dev)")
endif()

# One source per header of include/vs_grasping/.
set(_vs_servo_core_dir ${VS_GRASPING_SERVO_ROOT}/src/servo/core)
add_library(vs_grasping_servo_core
  ${_vs_servo_core_dir}/arm_kinematics.cpp
  ${_vs_servo_core_dir}/damped_pseudo_inverse.cpp
  ${_vs_servo_core_dir}/format_number.cpp
  ${_vs_servo_core_dir}/servo_controller.cpp
  ${_vs_servo_core_dir}/servo_law.cpp
  ${_vs_servo_core_dir}/servo_monitor.cpp
  ${_vs_servo_core_dir}/servo_params.cpp
  ${_vs_servo_core_dir}/servo_status.cpp)
set_target_properties(vs_grasping_servo_core PROPERTIES
  CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON POSITION_INDEPENDENT_CODE ON)
target_include_directories(vs_grasping_servo_core PUBLIC ${VS_GRASPING_SERVO_ROOT}/include)
target_include_directories(vs_grasping_servo_core SYSTEM PUBLIC
  ${EIGEN3_INCLUDE_DIRS} ${VS_GRASPING_SERVO_VISP_INCLUDE_DIRS})
target_include_directories(vs_grasping_servo_core SYSTEM PRIVATE
  ${orocos_kdl_INCLUDE_DIRS} ${kdl_parser_INCLUDE_DIRS} ${urdfdom_INCLUDE_DIRS})
target_link_libraries(vs_grasping_servo_core
  PUBLIC ${VS_GRASPING_SERVO_VISP_LIBRARIES}
  PRIVATE ${orocos_kdl_LIBRARIES} ${VS_GRASPING_KDL_PARSER_LIBRARY} ${urdfdom_LIBRARIES})

if(DEFINED CATKIN_PACKAGE_LIB_DESTINATION)
  install(TARGETS vs_grasping_servo_core
    ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
    LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
    RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
endif()

if(CATKIN_ENABLE_TESTING)
  find_program(XACRO_EXECUTABLE xacro HINTS ${VS_GRASPING_SERVO_ROOT}/.venv/bin)
  set(_vs_servo_xacro_cmd ${XACRO_EXECUTABLE})
  if(NOT XACRO_EXECUTABLE AND PYTHON_EXECUTABLE)
    # No xacro script on PATH: use the xacro module of catkin's Python, if it has one.
    execute_process(COMMAND ${PYTHON_EXECUTABLE} -c "import xacro"
      RESULT_VARIABLE _vs_servo_no_xacro OUTPUT_QUIET ERROR_QUIET)
    if(_vs_servo_no_xacro EQUAL 0)
      set(_vs_servo_xacro_cmd ${PYTHON_EXECUTABLE} -c "__import__('xacro').main()")
    endif()
  endif()
  if(NOT _vs_servo_xacro_cmd)
    message(FATAL_ERROR "servo_core: xacro not found (PATH, .venv/bin, python module): "
      "cannot generate the URDFs of test_servo_core")
  else()
    set(VS_GRASPING_SERVO_TEST_URDF_DIR ${CMAKE_CURRENT_BINARY_DIR}/servo_test_urdf)
    set(_vs_servo_xacro ${VS_GRASPING_SERVO_ROOT}/urdf/mbot_kinova.urdf.xacro)
    set(_vs_servo_xacro_deps ${_vs_servo_xacro}
      ${VS_GRASPING_SERVO_ROOT}/urdf/j2s6s300.xacro ${VS_GRASPING_SERVO_ROOT}/urdf/wrist_tags.xacro)
    # name | xacro arguments (the simulated truth has no errors)
    set(_vs_servo_urdfs
      "mbot_kinova_true|"
      "mbot_kinova_mount_8cm|arm_mount_error:=0 -0.08 0 0 0 0"
      "mbot_kinova_mount_8cm_rot|arm_mount_error:=0.02 -0.07 0.03 0.05 -0.05 0.10")
    set(_vs_servo_urdf_files)
    foreach(_entry ${_vs_servo_urdfs})
      string(REPLACE "|" ";" _parts "${_entry}")
      list(GET _parts 0 _name)
      list(LENGTH _parts _nparts)
      set(_args)
      if(_nparts GREATER 1)
        list(GET _parts 1 _args)
      endif()
      set(_out ${VS_GRASPING_SERVO_TEST_URDF_DIR}/${_name}.urdf)
      add_custom_command(OUTPUT ${_out}
        COMMAND ${CMAKE_COMMAND} -E make_directory ${VS_GRASPING_SERVO_TEST_URDF_DIR}
        COMMAND ${CMAKE_COMMAND} -E env ROS_PACKAGE_PATH=${VS_GRASPING_SERVO_ROOT}
          ${_vs_servo_xacro_cmd} ${_vs_servo_xacro} ${_args} -o ${_out}
        DEPENDS ${_vs_servo_xacro_deps}
        COMMENT "xacro: servo test model ${_name}.urdf"
        VERBATIM)
      list(APPEND _vs_servo_urdf_files ${_out})
    endforeach()
    add_custom_target(vs_grasping_servo_test_urdf DEPENDS ${_vs_servo_urdf_files})

    catkin_add_gtest(test_servo_core
      ${VS_GRASPING_SERVO_ROOT}/test/servo/test_servo_core.cpp
      ${VS_GRASPING_SERVO_ROOT}/test/servo/test_servo_loop.cpp)
    if(TARGET test_servo_core)
      set_target_properties(test_servo_core PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
      target_link_libraries(test_servo_core vs_grasping_servo_core)
      target_compile_definitions(test_servo_core PRIVATE
        VS_GRASPING_TEST_URDF_DIR="${VS_GRASPING_SERVO_TEST_URDF_DIR}")
      add_dependencies(test_servo_core vs_grasping_servo_test_urdf)
    endif()
  endif()
endif()

# ------------------------------------------------------------------------------------------------
# servo_node: the roscpp wiring over the core (topics, tf, action), and bench_servo_core.
# Needs the package's generated messages (ServoStatus, VisualServoAction) and tf2_ros, which is
# not among the catkin COMPONENTS of CMakeLists.txt, so it is found here on its own.
# ------------------------------------------------------------------------------------------------
find_package(tf2_ros REQUIRED)
find_package(diagnostic_updater REQUIRED)   # servo_node's /diagnostics (libdiagnostic-updater-dev)

add_executable(servo_node
  ${VS_GRASPING_SERVO_ROOT}/src/servo/servo_node.cpp
  ${VS_GRASPING_SERVO_ROOT}/src/servo/node/servo_node_params.cpp
  ${VS_GRASPING_SERVO_ROOT}/src/servo/node/servo_node_conversions.cpp)
set_target_properties(servo_node PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_include_directories(servo_node SYSTEM PRIVATE
  ${CATKIN_DEVEL_PREFIX}/include ${catkin_INCLUDE_DIRS} ${tf2_ros_INCLUDE_DIRS} ${diagnostic_updater_INCLUDE_DIRS})
target_link_libraries(servo_node vs_grasping_servo_core ${catkin_LIBRARIES} ${tf2_ros_LIBRARIES}
  ${diagnostic_updater_LIBRARIES})
add_dependencies(servo_node ${PROJECT_NAME}_generate_messages_cpp)

# Control-step timing and closed-loop convergence on a kinematic plant, ROS-free; prints JSON.
# `rosrun vs_grasping bench_servo` (scripts/bench_servo) runs it next to a numpy implementation.
add_executable(bench_servo_core ${VS_GRASPING_SERVO_ROOT}/src/servo/bench_servo.cpp)
set_target_properties(bench_servo_core PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_link_libraries(bench_servo_core vs_grasping_servo_core)

if(DEFINED CATKIN_PACKAGE_BIN_DESTINATION)
  install(TARGETS servo_node bench_servo_core RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

if(CATKIN_ENABLE_TESTING)
  # The status constants of msg/ServoStatus.msg against the C++ enum (servo_status.h), both ways;
  # links the core for toString().
  catkin_add_gtest(test_servo_status_msg ${VS_GRASPING_SERVO_ROOT}/test/servo/test_servo_status_msg.cpp)
  if(TARGET test_servo_status_msg)
    set_target_properties(test_servo_status_msg PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
    target_include_directories(test_servo_status_msg SYSTEM PRIVATE
      ${CATKIN_DEVEL_PREFIX}/include ${catkin_INCLUDE_DIRS})
    target_link_libraries(test_servo_status_msg vs_grasping_servo_core ${catkin_LIBRARIES})
    target_compile_definitions(test_servo_status_msg PRIVATE
      VS_GRASPING_SERVO_STATUS_MSG="${VS_GRASPING_SERVO_ROOT}/msg/ServoStatus.msg")
    add_dependencies(test_servo_status_msg ${PROJECT_NAME}_generate_messages_cpp)
  endif()
endif()
