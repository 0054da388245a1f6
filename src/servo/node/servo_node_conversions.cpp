#include "servo_node_conversions.h"

#include <cmath>

#include <ros/console.h>

#include "vs_grasping/format_number.h"

namespace vs_grasping
{
namespace servo
{
namespace node
{
namespace
{

/// The rejection reason of a camera-frame measurement header, or "".
std::string checkHeader(const std_msgs::Header& h, double arrival, const char* what, const HeaderRules& rules)
{
  if (h.frame_id != rules.camera_frame)
    return std::string(what) + " frame_id '" + h.frame_id + "' is not the camera frame '" + rules.camera_frame + "'";
  if (h.stamp.isZero())
    return std::string(what) + " header.stamp is 0 (its age is unknown)";
  const double latency = arrival - h.stamp.toSec();
  if (latency > rules.max_latency)
    return std::string(what) + " captured " + formatNumber(latency) +
           " s before it arrived > max_measurement_latency " + formatNumber(rules.max_latency) + " s";
  if (latency < -rules.max_future)
    return std::string(what) + " stamped " + formatNumber(-latency) + " s in the future (clock mismatch?)";
  return std::string();
}

}  // namespace

Measurement toHandMeasurement(const geometry_msgs::PoseStamped& msg, double arrival, const HeaderRules& rules)
{
  Measurement m;
  m.arrival = arrival;
  m.latency = arrival - msg.header.stamp.toSec();
  const auto& p = msg.pose.position;
  const auto& o = msg.pose.orientation;
  m.p = Eigen::Vector3d(p.x, p.y, p.z);
  m.q = Eigen::Quaterniond(o.w, o.x, o.y, o.z);
  m.reject = checkHeader(msg.header, arrival, "hand pose", rules);
  if (m.reject.empty() && !m.p.allFinite())
    m.reject = "hand position is not finite (hand not detected)";
  m.valid = m.reject.empty();
  return m;
}

Measurement toTargetMeasurement(const geometry_msgs::PointStamped& msg, double arrival, const HeaderRules& rules)
{
  Measurement m;
  m.arrival = arrival;
  m.latency = arrival - msg.header.stamp.toSec();
  m.p = Eigen::Vector3d(msg.point.x, msg.point.y, msg.point.z);
  m.reject = checkHeader(msg.header, arrival, "target point", rules);
  if (m.reject.empty() && !m.p.allFinite())
    m.reject = "target point is not finite (target not detected)";
  m.valid = m.reject.empty();
  return m;
}

ChainJointReader::ChainJointReader(const std::vector<JointInfo>& chain)
{
  for (const JointInfo& j : chain)
    names_.push_back(j.name);
}

bool ChainJointReader::read(const sensor_msgs::JointState& msg, Eigen::VectorXd& q)
{
  if (index_.size() != names_.size() || !indexMatches(msg))
  {
    std::vector<size_t> idx;
    for (const std::string& name : names_)
    {
      size_t k = 0;
      while (k < msg.name.size() && msg.name[k] != name)
        ++k;
      if (k == msg.name.size())
        return false;
      idx.push_back(k);
    }
    index_ = idx;
  }
  Eigen::VectorXd positions(names_.size());
  for (size_t i = 0; i < index_.size(); ++i)
  {
    if (index_[i] >= msg.position.size())
      return false;
    positions(i) = msg.position[index_[i]];
  }
  q = positions;
  return true;
}

bool ChainJointReader::indexMatches(const sensor_msgs::JointState& msg) const
{
  for (size_t i = 0; i < index_.size(); ++i)
    if (index_[i] >= msg.name.size() || msg.name[index_[i]] != names_[i])
      return false;
  return true;
}

Eigen::Isometry3d lookupCameraPose(const tf2_ros::Buffer& tf, const std::string& root_link,
                                   const std::string& camera_frame, double max_tf_age, double t, std::string* why)
{
  Eigen::Isometry3d T;
  T.matrix().setConstant(std::numeric_limits<double>::quiet_NaN());
  try
  {
    const geometry_msgs::TransformStamped ts = tf.lookupTransform(root_link, camera_frame, ros::Time(0));
    const double age = t - ts.header.stamp.toSec();
    if (!ts.header.stamp.isZero() && age > max_tf_age)
    {
      *why = "tf " + root_link + " <- " + camera_frame + " is " + formatNumber(age) + " s old > max_tf_age " +
             formatNumber(max_tf_age) + " s";
      return T;
    }
    const auto& r = ts.transform.rotation;
    const auto& p = ts.transform.translation;
    T.setIdentity();
    T.linear() = Eigen::Quaterniond(r.w, r.x, r.y, r.z).normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(p.x, p.y, p.z);
    why->clear();
  }
  catch (const tf2::TransformException& e)
  {
    *why = std::string("tf: ") + e.what();
  }
  return T;
}

ServoInput toServoInput(double t, const NodeInputs& in, const Eigen::Quaterniond& desired_orientation,
                        const Eigen::Isometry3d& T_0_c)
{
  ServoInput input;
  input.now = t;
  input.q = in.q;
  input.joint_stamp = in.joint_arrival;
  input.hand_c = in.hand.p;
  input.hand_orientation_c = in.hand.q;
  input.hand_stamp = in.hand.arrival;
  input.hand_valid = in.hand.valid;
  input.target_c = in.target.p;
  input.target_orientation_c = desired_orientation;
  input.target_stamp = in.target.arrival;
  input.target_valid = in.target.valid;
  input.T_0_c = T_0_c;
  return input;
}

std::string toServoGoal(const vs_grasping::VisualServoGoal& goal, const ServoParams& params, ServoGoal& g,
                        Eigen::Quaterniond& desired_orientation)
{
  g = ServoGoal::fromParams(params);
  if (goal.stopping_distance != 0.0)
    g.stopping_distance = goal.stopping_distance;
  if (goal.timeout != 0.0)
    g.timeout = goal.timeout;
  g.use_rotation = goal.use_rotation;
  if (!g.use_rotation)
    return std::string();
  const auto& o = goal.desired_orientation;
  const Eigen::Quaterniond qd(o.w, o.x, o.y, o.z);
  if (!qd.coeffs().allFinite() || std::abs(qd.norm() - 1.0) > 1e-3)
    return "servo goal field 'desired_orientation' has norm " + formatNumber(qd.norm()) +
           ": a use_rotation goal needs a unit quaternion (hand_tool orientation in the camera frame)";
  desired_orientation = qd;
  return std::string();
}

std::string inputProblem(StatusCode code, double t, const NodeInputs& in)
{
  auto stale = [&](const Measurement& m, const char* topic) {
    if (!m.reject.empty())
      return " [" + m.reject + "]";
    if (!std::isfinite(m.arrival))
      return std::string(" [no ") + topic + " received]";
    return std::string(" [last ") + topic + " arrived " + formatNumber(t - m.arrival) + " s ago]";
  };
  if (code == StatusCode::MARKER_LOST)
    return in.tf_problem.empty() || !in.hand.reject.empty() ? stale(in.hand, "hand_pose")
                                                            : " [" + in.tf_problem + "]";
  if (code == StatusCode::NO_TARGET)
    return stale(in.target, "target_point");
  if (code == StatusCode::NO_JOINT_STATE)
    return in.q.size() == 0 ? std::string(" [no /joint_states with the joints of the chain]")
                            : " [last /joint_states arrived " + formatNumber(t - in.joint_arrival) + " s ago]";
  return std::string();
}

sensor_msgs::JointState toVelocityCommand(const std::vector<std::string>& joint_names, const Eigen::VectorXd& qdot,
                                          double t)
{
  sensor_msgs::JointState m;
  m.header.stamp = ros::Time(t);
  m.name = joint_names;
  m.velocity.assign(qdot.data(), qdot.data() + qdot.size());
  return m;
}

vs_grasping::VisualServoResult toResult(StatusCode code, const std::string& message,
                                        const Eigen::Vector3d& final_error, double final_error_norm,
                                        double duration)
{
  vs_grasping::VisualServoResult r;
  r.code = static_cast<int8_t>(code);
  r.code_name = toString(code);
  r.message = message;
  r.final_error_vector.x = final_error.x();
  r.final_error_vector.y = final_error.y();
  r.final_error_vector.z = final_error.z();
  r.final_error = final_error_norm;
  r.duration = duration;
  return r;
}

vs_grasping::VisualServoFeedback toFeedback(const ServoCommand& c, const std::string& message)
{
  vs_grasping::VisualServoFeedback f;
  f.code = static_cast<int8_t>(c.code);
  f.message = message;
  f.error.x = c.error_c.x();
  f.error.y = c.error_c.y();
  f.error.z = c.error_c.z();
  f.error_norm = c.error_norm;
  f.rotation_error = c.rotation_error;
  f.manipulability = c.manipulability;
  return f;
}

vs_grasping::ServoStatus toStatus(double t, const std::string& camera_frame, bool active, StatusCode code,
                                  const std::string& message, const ServoCommand& c,
                                  const std::vector<std::string>& joint_names, const NodeInputs& in)
{
  vs_grasping::ServoStatus s;
  s.header.stamp = ros::Time(t);
  s.header.frame_id = camera_frame;
  s.active = active;
  s.code = static_cast<int8_t>(code);
  s.code_name = toString(code);
  s.message = message;
  s.error.x = c.error_c.x();
  s.error.y = c.error_c.y();
  s.error.z = c.error_c.z();
  s.error_norm = c.error_norm;
  s.rotation_error = c.rotation_error;
  s.manipulability = c.manipulability;
  s.min_singular_value = c.min_singular_value;
  s.damping = c.damping;
  s.joint_speed_scale = c.joint_speed_scale;
  s.joint_limit_scale = c.joint_limit_scale;
  s.limited_joint = c.limited_joint >= 0 ? joint_names[c.limited_joint] : std::string();
  s.at_joint_limit = c.at_joint_limit;
  s.hand_age = t - in.hand.arrival;
  s.target_age = t - in.target.arrival;
  s.hand_latency = in.hand.latency;
  s.target_latency = in.target.latency;
  s.joint_names = joint_names;
  s.velocity.assign(c.qdot.data(), c.qdot.data() + c.qdot.size());
  return s;
}

Logger rosconsoleLogger()
{
  return [](LogLevel level, const std::string& text) {
    switch (level)
    {
      case LogLevel::DEBUG: ROS_DEBUG_NAMED("servo", "%s", text.c_str()); break;
      case LogLevel::INFO: ROS_INFO_NAMED("servo", "%s", text.c_str()); break;
      case LogLevel::WARN: ROS_WARN_NAMED("servo", "%s", text.c_str()); break;
      case LogLevel::ERROR: ROS_ERROR_NAMED("servo", "%s", text.c_str()); break;
    }
  };
}

}  // namespace node
}  // namespace servo
}  // namespace vs_grasping
