#include "servo_node_params.h"

#include <cmath>
#include <set>
#include <stdexcept>
#include <vector>

#include <ros/param.h>
#include <xmlrpcpp/XmlRpcValue.h>

#include "vs_grasping/format_number.h"

namespace vs_grasping
{
namespace servo
{
namespace node
{
namespace
{

/// Records every key it reads, so that rejectUnknown() can refuse the rest.
class ParamReader
{
public:
  explicit ParamReader(const ros::NodeHandle& pnh) : pnh_(pnh) {}

  template <typename T>
  void get(const std::string& key, T& value, const char* what)
  {
    known_.insert(key);
    if (pnh_.hasParam(key) && !pnh_.getParam(key, value))
      throw std::invalid_argument("parameter '" + pnh_.resolveName(key) + "' has the wrong type: must be " +
                                  what);
  }

  /// A list of numbers; integers are accepted too (YAML `[1, 1, 1]`).
  void get(const std::string& key, std::vector<double>& value, const char* what)
  {
    known_.insert(key);
    XmlRpc::XmlRpcValue v;
    if (!pnh_.getParam(key, v))
      return;
    const auto bad = [&] {
      return std::invalid_argument("parameter '" + pnh_.resolveName(key) + "' has the wrong type: must be " + what);
    };
    if (v.getType() != XmlRpc::XmlRpcValue::TypeArray)
      throw bad();
    value.clear();
    for (int i = 0; i < v.size(); ++i)
    {
      if (v[i].getType() == XmlRpc::XmlRpcValue::TypeDouble)
        value.push_back(static_cast<double>(v[i]));
      else if (v[i].getType() == XmlRpc::XmlRpcValue::TypeInt)
        value.push_back(static_cast<int>(v[i]));
      else
        throw bad();
    }
  }

  void rejectUnknown() const
  {
    std::vector<std::string> names;
    ros::param::getParamNames(names);
    const std::string prefix = pnh_.getNamespace() + "/";
    for (const std::string& n : names)
    {
      if (n.compare(0, prefix.size(), prefix) != 0)
        continue;
      const std::string rel = n.substr(prefix.size());  // "gain", or "diagnostics/period"
      const std::string key = rel.substr(0, rel.find('/'));
      if (!known_.count(rel) && !known_.count(key))
      {
        std::string list;
        for (const std::string& k : known_)
          list += (list.empty() ? "" : ", ") + k;
        throw std::invalid_argument("unknown parameter '" + n + "' (known: " + list + ")");
      }
    }
  }

private:
  ros::NodeHandle pnh_;
  std::set<std::string> known_;
};

}  // namespace

std::string NodeParams::validate() const
{
  auto bad = [](const char* field, double v, const char* must, const char* unit) {
    return std::string("servo_node parameter '") + field + "' = " + formatNumber(v) +
           " is out of range: must be " + must + " (" + unit + ")";
  };
  if (camera_frame.empty())
    return "servo_node parameter 'camera_frame' is empty: must name the camera optical frame";
  if (!(control_rate >= 1.0 && control_rate <= 1000.0))
    return bad("control_rate", control_rate, "in [1, 1000]", "Hz");
  if (!(max_measurement_latency > 0.0) || !std::isfinite(max_measurement_latency))
    return bad("max_measurement_latency", max_measurement_latency, "> 0", "s");
  if (!(max_tf_age > 0.0) || !std::isfinite(max_tf_age))
    return bad("max_tf_age", max_tf_age, "> 0", "s");
  if (!(diagnostics_period >= 0.05 && diagnostics_period <= 10.0))
    return bad("diagnostics/period", diagnostics_period, "in [0.05, 10]", "s");
  if (!(hand_pose_age_warn > 0.0 && hand_pose_age_warn <= hand_pose_age_error) || !std::isfinite(hand_pose_age_error))
    return bad("diagnostics/hand_pose_age_warn", hand_pose_age_warn, "> 0 and <= diagnostics/hand_pose_age_error", "s");
  if (!(joint_state_age_warn > 0.0 && joint_state_age_warn <= joint_state_age_error) ||
      !std::isfinite(joint_state_age_error))
    return bad("diagnostics/joint_state_age_warn", joint_state_age_warn,
               "> 0 and <= diagnostics/joint_state_age_error", "s");
  return std::string();
}

void readParams(const ros::NodeHandle& pnh, ServoParams& p, NodeParams& n)
{
  ParamReader r(pnh);
  r.get("root_link", p.root_link, "a link name (string)");
  r.get("tip_link", p.tip_link, "a link name (string)");
  r.get("camera_frame", n.camera_frame, "a frame name (string)");
  r.get("gain", p.gain, "a number (1/s)");
  r.get("adaptive_gain", p.adaptive_gain, "a bool");
  r.get("gain_at_zero", p.gain_at_zero, "a number (1/s)");
  r.get("gain_at_infinity", p.gain_at_infinity, "a number (1/s)");
  r.get("gain_slope_at_zero", p.gain_slope_at_zero, "a number (1/(s m))");
  r.get("rotation_gain", p.rotation_gain, "a number (1/s)");
  r.get("orientation_hold_gain", p.orientation_hold_gain, "a number (1/s)");
  r.get("max_linear_speed", p.max_linear_speed, "a number (m/s)");
  r.get("max_angular_speed", p.max_angular_speed, "a number (rad/s)");
  r.get("singular_value_threshold", p.singular_value_threshold, "a number (m/rad)");
  r.get("max_damping", p.max_damping, "a number (m/rad)");
  r.get("max_joint_speeds", p.max_joint_speeds, "a list of numbers (rad/s, chain order)");
  r.get("joint_speed_fraction", p.joint_speed_fraction, "a number (fraction, 0..1)");
  r.get("joint_limit_margin", p.joint_limit_margin, "a number (rad)");
  r.get("stopping_distance", p.stopping_distance, "a number (m)");
  r.get("stopping_angle", p.stopping_angle, "a number (rad)");
  r.get("servo_timeout", p.servo_timeout, "a number (s)");
  r.get("measurement_timeout", p.measurement_timeout, "a number (s)");
  r.get("lost_abort_time", p.lost_abort_time, "a number (s)");
  r.get("limit_window", p.limit_window, "a number (s)");
  r.get("min_progress", p.min_progress, "a number (m)");
  r.get("control_rate", n.control_rate, "a number (Hz)");
  r.get("max_measurement_latency", n.max_measurement_latency, "a number (s)");
  r.get("max_tf_age", n.max_tf_age, "a number (s)");
  r.get("diagnostics/period", n.diagnostics_period, "a number (s)");
  r.get("diagnostics/hand_pose_age_warn", n.hand_pose_age_warn, "a number (s)");
  r.get("diagnostics/hand_pose_age_error", n.hand_pose_age_error, "a number (s)");
  r.get("diagnostics/joint_state_age_warn", n.joint_state_age_warn, "a number (s)");
  r.get("diagnostics/joint_state_age_error", n.joint_state_age_error, "a number (s)");
  r.rejectUnknown();
  // The run's mode comes from each goal (use_rotation); ServoParams::mode is not a node parameter.
  std::string e = p.validate();
  if (e.empty())
    e = n.validate();
  if (e.empty() && p.measurement_timeout < 1.0 / n.control_rate)
    e = "servo parameter 'measurement_timeout' = " + formatNumber(p.measurement_timeout) +
        " s is shorter than one control period (1/control_rate = " + formatNumber(1.0 / n.control_rate) + " s)";
  if (!e.empty())
    throw std::invalid_argument(e);
}

}  // namespace node
}  // namespace servo
}  // namespace vs_grasping
