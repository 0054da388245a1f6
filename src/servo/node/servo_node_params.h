// servo_node's private ROS parameters -> the validated ServoParams (core) and NodeParams (node).
#pragma once

#include <string>

#include <ros/node_handle.h>

#include "vs_grasping/servo_params.h"

namespace vs_grasping
{
namespace servo
{
namespace node
{

/// Node-only settings (the core's are in ServoParams). Units in the comments and in config/servo.yaml.
struct NodeParams
{
  std::string camera_frame = "camera_rgb_optical_frame";  ///< frame of hand_pose and target_point
  double control_rate = 100.0;             ///< Hz, command and status rate (Kinova driver: 100)
  double max_measurement_latency = 0.25;   ///< s, arrival - header stamp above this: message rejected
  double max_tf_age = 0.5;                 ///< s, T_c^0 from tf older than this: camera pose invalid
  // /diagnostics (~diagnostics/*, the names and defaults of vs_grasping.diagnostics.DiagnosticsParams)
  double diagnostics_period = 0.5;         ///< s of wall time between /diagnostics messages
  double hand_pose_age_warn = 0.5;         ///< s since hand_pose / target_point arrived, during a run: WARN
  double hand_pose_age_error = 2.0;        ///< s: ERROR
  double joint_state_age_warn = 0.1;       ///< s since /joint_states arrived: WARN
  double joint_state_age_error = 0.5;      ///< s: ERROR

  /// Empty when every field is in range, else a message naming the first bad one.
  std::string validate() const;
};

/// Reads the private parameters of pnh once. Throws std::invalid_argument naming the key for an
/// unknown key or a present one of the wrong type (a typo must not silently leave a default in
/// place), and naming the field for a value out of range.
void readParams(const ros::NodeHandle& pnh, ServoParams& p, NodeParams& n);

}  // namespace node
}  // namespace servo
}  // namespace vs_grasping
