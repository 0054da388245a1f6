// servo_node's ROS messages <-> the servo core's types: measurements in, goal, command, result,
// feedback and status out. No node state: the node passes in what each message reports.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <geometry_msgs/PointStamped.h>
#include <geometry_msgs/PoseStamped.h>
#include <sensor_msgs/JointState.h>
#include <tf2_ros/buffer.h>

#include <vs_grasping/ServoStatus.h>
#include <vs_grasping/VisualServoAction.h>

#include "vs_grasping/servo_controller.h"

namespace vs_grasping
{
namespace servo
{
namespace node
{

/// Last message of one measured input. `arrival` is when it was received (ROS clock, s): the
/// staleness clock. `valid` false: it arrived but was unusable (reason in `reject`).
struct Measurement
{
  double arrival = -std::numeric_limits<double>::infinity();
  double latency = std::numeric_limits<double>::quiet_NaN();  ///< s, arrival - header stamp
  bool valid = false;
  std::string reject;     ///< why the last message was refused, empty if accepted
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

/// The node's latest inputs, as the core gets them and as failure messages describe them.
struct NodeInputs
{
  Measurement hand, target;
  Eigen::VectorXd q;  ///< chain order; empty until a /joint_states message had the whole chain
  double joint_arrival = -std::numeric_limits<double>::infinity();
  std::string tf_problem;  ///< why the last camera pose lookup failed, empty if it worked
};

/// What a camera-frame measurement's header must satisfy.
struct HeaderRules
{
  std::string camera_frame;
  double max_latency;  ///< s, arrival - stamp above this: refused
  double max_future;   ///< s, stamp - arrival above this: refused (clock mismatch)
};

/// hand_pose / target_point as a Measurement that arrived at `arrival` (s); refused (valid false,
/// reason in reject) for a bad header or a non-finite point.
Measurement toHandMeasurement(const geometry_msgs::PoseStamped& msg, double arrival, const HeaderRules& rules);
Measurement toTargetMeasurement(const geometry_msgs::PointStamped& msg, double arrival, const HeaderRules& rules);

/// Picks the chain's joint positions out of /joint_states, whose messages may carry other joints
/// in any order (other publishers); the name -> index map is rebuilt only when it stops matching.
class ChainJointReader
{
public:
  explicit ChainJointReader(const std::vector<JointInfo>& chain);
  const std::vector<std::string>& names() const { return names_; }
  /// False, q untouched, when msg lacks a chain joint or its position.
  bool read(const sensor_msgs::JointState& msg, Eigen::VectorXd& q);

private:
  bool indexMatches(const sensor_msgs::JointState& msg) const;

  std::vector<std::string> names_;
  std::vector<size_t> index_;
};

/// T_c^0 = root_link <- camera_frame from tf at time t (s), or all NaN with the reason in *why
/// (no transform, or one older than max_tf_age s); *why is cleared on success.
Eigen::Isometry3d lookupCameraPose(const tf2_ros::Buffer& tf, const std::string& root_link,
                                   const std::string& camera_frame, double max_tf_age, double t, std::string* why);

/// The core's input at time t (s): the node's latest inputs, the goal's desired hand orientation
/// and the camera pose T_c^0.
ServoInput toServoInput(double t, const NodeInputs& in, const Eigen::Quaterniond& desired_orientation,
                        const Eigen::Isometry3d& T_0_c);

/// The action goal as a ServoGoal (zero stopping_distance / timeout: the parameters' values).
/// Returns why the goal is invalid, or "" and then, for a use_rotation goal, sets
/// desired_orientation (hand_tool in the camera frame).
std::string toServoGoal(const vs_grasping::VisualServoGoal& goal, const ServoParams& params, ServoGoal& g,
                        Eigen::Quaterniond& desired_orientation);

/// The node's reason for a stale/invalid input behind `code` at time t (s), appended to the core's
/// message; "" for codes that are not about inputs.
std::string inputProblem(StatusCode code, double t, const NodeInputs& in);

/// The joint velocity command (rad/s), stamped t (s).
sensor_msgs::JointState toVelocityCommand(const std::vector<std::string>& joint_names, const Eigen::VectorXd& qdot,
                                          double t);

vs_grasping::VisualServoResult toResult(StatusCode code, const std::string& message,
                                        const Eigen::Vector3d& final_error, double final_error_norm,
                                        double duration);

vs_grasping::VisualServoFeedback toFeedback(const ServoCommand& c, const std::string& message);

/// The servo_status message at time t (s): the run's code and message (active: a goal runs),
/// the core's last command, and the ages and latencies of the inputs.
vs_grasping::ServoStatus toStatus(double t, const std::string& camera_frame, bool active, StatusCode code,
                                  const std::string& message, const ServoCommand& c,
                                  const std::vector<std::string>& joint_names, const NodeInputs& in);

/// Core log lines -> rosconsole (logger "servo" under the package's).
Logger rosconsoleLogger();

}  // namespace node
}  // namespace servo
}  // namespace vs_grasping
