// ServoParams / ServoGoal validation: every message names the field, its value, the rule and the unit.
#include "vs_grasping/servo_params.h"

#include <cmath>
#include <stdexcept>

#include "vs_grasping/format_number.h"

namespace vs_grasping
{
namespace servo
{

namespace
{
// Returns a message when !(ok), naming the field, its value, the rule and the unit.
std::string rule(bool ok, const char* what, const char* field, double value, const char* must,
                 const char* unit)
{
  if (ok)
    return std::string();
  return std::string(what) + " '" + field + "' = " + formatNumber(value) + " is out of range: must be " + must +
         " (" + unit + ")";
}
}  // namespace

std::string ServoParams::validate() const
{
  const char* P = "servo parameter";
  auto finite = [](double v) { return std::isfinite(v); };
  std::string e;
  auto check = [&](bool ok, const char* field, double value, const char* must, const char* unit) {
    if (e.empty())
      e = rule(ok && finite(value), P, field, value, must, unit);
  };
  if (root_link.empty())
    return "servo parameter 'root_link' is empty: must name the arm root link of the URDF";
  if (tip_link.empty())
    return "servo parameter 'tip_link' is empty: must name the hand point link of the URDF";
  check(gain > 0.0, "gain", gain, "> 0", "1/s");
  if (adaptive_gain)
  {
    check(gain_at_zero > 0.0, "gain_at_zero", gain_at_zero, "> 0", "1/s");
    check(gain_at_infinity > 0.0, "gain_at_infinity", gain_at_infinity, "> 0", "1/s");
    check(gain_at_infinity <= gain_at_zero, "gain_at_infinity", gain_at_infinity,
          "<= gain_at_zero", "1/s");
    check(gain_slope_at_zero >= 0.0, "gain_slope_at_zero", gain_slope_at_zero, ">= 0", "1/(s m)");
  }
  check(rotation_gain >= 0.0, "rotation_gain", rotation_gain, ">= 0", "1/s");
  check(orientation_hold_gain >= 0.0, "orientation_hold_gain", orientation_hold_gain, ">= 0", "1/s");
  check(max_linear_speed > 0.0, "max_linear_speed", max_linear_speed, "> 0", "m/s");
  check(max_angular_speed > 0.0, "max_angular_speed", max_angular_speed, "> 0", "rad/s");
  check(singular_value_threshold >= 0.0, "singular_value_threshold", singular_value_threshold,
        ">= 0", "m/rad");
  check(max_damping >= 0.0, "max_damping", max_damping, ">= 0", "m/rad");
  for (size_t i = 0; i < max_joint_speeds.size() && e.empty(); ++i)
  {
    const std::string f = "max_joint_speeds[" + std::to_string(i) + "]";
    e = rule(max_joint_speeds[i] > 0.0 && finite(max_joint_speeds[i]), P, f.c_str(),
             max_joint_speeds[i], "> 0", "rad/s");
  }
  check(joint_speed_fraction > 0.0 && joint_speed_fraction <= 1.0, "joint_speed_fraction",
        joint_speed_fraction, "in (0, 1]", "fraction of the joint speed limits");
  check(joint_limit_margin >= 0.0, "joint_limit_margin", joint_limit_margin, ">= 0", "rad");
  check(stopping_distance > 0.0, "stopping_distance", stopping_distance, "> 0", "m");
  check(stopping_angle > 0.0, "stopping_angle", stopping_angle, "> 0", "rad");
  check(servo_timeout > 0.0, "servo_timeout", servo_timeout, "> 0", "s");
  check(measurement_timeout > 0.0, "measurement_timeout", measurement_timeout, "> 0", "s");
  check(lost_abort_time >= 0.0, "lost_abort_time", lost_abort_time, ">= 0", "s");
  check(limit_window > 0.0, "limit_window", limit_window, "> 0", "s");
  check(min_progress >= 0.0, "min_progress", min_progress, ">= 0", "m");
  return e;
}

void ServoParams::validateOrThrow() const
{
  const std::string e = validate();
  if (!e.empty())
    throw std::invalid_argument(e);
}

ServoGoal ServoGoal::fromParams(const ServoParams& p)
{
  ServoGoal g;
  g.stopping_distance = p.stopping_distance;
  g.timeout = p.servo_timeout;
  g.use_rotation = (p.mode == ServoMode::FULL_POSE);
  return g;
}

std::string ServoGoal::validate() const
{
  const char* G = "servo goal field";
  std::string e = rule(stopping_distance > 0.0 && std::isfinite(stopping_distance), G,
                       "stopping_distance", stopping_distance, "> 0", "m");
  if (e.empty())
    e = rule(timeout > 0.0 && !std::isnan(timeout), G, "timeout", timeout, "> 0", "s");
  return e;
}

}  // namespace servo
}  // namespace vs_grasping
