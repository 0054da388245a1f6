// Termination logic of one servo run (ServoMonitor).
#include "vs_grasping/servo_monitor.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "vs_grasping/format_number.h"

namespace vs_grasping
{
namespace servo
{

ServoMonitor::ServoMonitor(const ServoParams& params) : params_(params) {}

void ServoMonitor::start(double now, double stopping_distance, double timeout, bool check_angle)
{
  stopping_distance_ = stopping_distance;
  timeout_ = timeout;
  check_angle_ = check_angle;
  started_ = true;
  finished_ = false;
  t_start_ = now;
  lost_ = false;
  lost_since_ = now;
  best_error_ = std::numeric_limits<double>::infinity();
  t_progress_ = now;
  limit_on_ = false;
  limit_since_ = now;
  set(StatusCode::RUNNING, describe(StatusCode::RUNNING));
}

void ServoMonitor::set(StatusCode code, const std::string& message)
{
  code_ = code;
  message_ = message;
}

void ServoMonitor::finish(StatusCode code, const std::string& message)
{
  if (finished_)
    return;
  finished_ = true;
  set(code, message);
}

void ServoMonitor::reject(StatusCode code, const std::string& message)
{
  started_ = true;
  finished_ = true;
  set(code, message);
}

StatusCode ServoMonitor::update(double now, const InputHealth& health, bool measured,
                                double error_norm, double rotation_error, bool limit_active,
                                const std::string& limit_reason)
{
  if (!started_ || finished_)
    return code_;
  if (now - t_start_ > timeout_)
  {
    finish(StatusCode::SERVO_TIMEOUT, "no success after " + formatNumber(timeout_) + " s (best error " +
                                          formatNumber(best_error_) + " m)");
    return code_;
  }
  if (!health.ok())
  {
    const StatusCode c = !health.joints_ok ? StatusCode::NO_JOINT_STATE
                         : !health.hand_ok ? StatusCode::MARKER_LOST
                                           : StatusCode::NO_TARGET;
    if (!lost_)
    {
      lost_ = true;
      lost_since_ = now;
    }
    // Nothing moves while inputs are missing: restart the progress and limit windows.
    t_progress_ = now;
    limit_on_ = false;
    if (now - lost_since_ >= params_.lost_abort_time)
      finish(c, std::string(describe(c)) + " for " + formatNumber(now - lost_since_) + " s, aborted");
    else
      set(c, std::string(describe(c)) + ", command zero, waiting");
    return code_;
  }
  lost_ = false;
  if (!measured)
  {
    if (code_ != StatusCode::RUNNING)
      set(StatusCode::RUNNING, describe(StatusCode::RUNNING));
    return code_;
  }
  if (error_norm < stopping_distance_ && (!check_angle_ || rotation_error < params_.stopping_angle))
  {
    best_error_ = std::min(best_error_, error_norm);
    finish(StatusCode::SUCCESS, "error " + formatNumber(error_norm) + " m < stopping distance " +
                                    formatNumber(stopping_distance_) + " m");
    return code_;
  }
  if (error_norm < best_error_ - params_.min_progress || !std::isfinite(best_error_))
  {
    best_error_ = error_norm;
    t_progress_ = now;
  }
  if (limit_active)
  {
    if (!limit_on_)
    {
      limit_on_ = true;
      limit_since_ = now;
    }
    if (now - limit_since_ >= params_.limit_window && now - t_progress_ >= params_.limit_window)
    {
      finish(StatusCode::KINEMATIC_LIMIT,
             "error stuck at " + formatNumber(error_norm) + " m for " + formatNumber(now - t_progress_) +
                 " s: " + (limit_reason.empty() ? std::string("against a joint limit or singularity") : limit_reason));
      return code_;
    }
  }
  else
  {
    limit_on_ = false;
  }
  if (code_ != StatusCode::RUNNING)
    set(StatusCode::RUNNING, describe(StatusCode::RUNNING));
  return code_;
}

}  // namespace servo
}  // namespace vs_grasping
