// ServoController: one control step = law + damped inverse kinematics + joint limits + monitor.
#include "vs_grasping/servo_controller.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#include "vs_grasping/format_number.h"
#include "vs_grasping/servo_law.h"

namespace vs_grasping
{
namespace servo
{

namespace
{
ArmKinematics&& validated(ArmKinematics&& k, const ServoParams& p)
{
  p.validateOrThrow();
  if (!p.max_joint_speeds.empty() && static_cast<int>(p.max_joint_speeds.size()) != k.numJoints())
    throw std::invalid_argument("servo parameter 'max_joint_speeds' has " +
                                std::to_string(p.max_joint_speeds.size()) +
                                " entries, the chain has " + std::to_string(k.numJoints()) +
                                " joints (rad/s, chain order)");
  return std::move(k);
}
}  // namespace

ServoController::ServoController(ArmKinematics kinematics, const ServoParams& params)
  : kin_(validated(std::move(kinematics), params))
  , params_(params)
  , goal_(ServoGoal::fromParams(params))
  , monitor_(params)
  , pinv_(params.singular_value_threshold, params.max_damping)
{
  const int n = kin_.numJoints();
  max_speeds_.resize(n);
  for (int i = 0; i < n; ++i)
  {
    const double v = params_.max_joint_speeds.empty() ? kin_.joints()[i].max_speed
                                                      : params_.max_joint_speeds[i];
    max_speeds_(i) = v * params_.joint_speed_fraction;
  }
  if (params_.adaptive_gain)
    lambda_.initStandard(params_.gain_at_zero, params_.gain_at_infinity, params_.gain_slope_at_zero);
  else
    lambda_.initFromConstant(params_.gain);
  J_.resize(6, n);
  Jd_.resize(6, n);
  u_.resize(6);
  qdot_free_ = Eigen::VectorXd::Zero(n);
  zeroCommand();
}

ServoController ServoController::fromUrdf(const std::string& urdf_xml, const ServoParams& params)
{
  params.validateOrThrow();
  return ServoController(ArmKinematics(urdf_xml, params.root_link, params.tip_link), params);
}

void ServoController::zeroCommand()
{
  cmd_.qdot.setZero(kin_.numJoints());
  cmd_.twist.setZero();
  qdot_free_.setZero(kin_.numJoints());
}

StatusCode ServoController::start(double now, const ServoGoal& goal)
{
  const std::string e = goal.validate();
  zeroCommand();
  if (!e.empty())
  {
    monitor_.reject(StatusCode::INVALID_GOAL, e);  // also ends a run in progress
    cmd_.code = StatusCode::INVALID_GOAL;
    cmd_.finished = true;
    cmd_.message = e;
    last_logged_ = StatusCode::INVALID_GOAL;
    log(LogLevel::ERROR, "servo goal rejected: " + e);
    return StatusCode::INVALID_GOAL;
  }
  goal_ = goal;
  use_rotation_ = goal.use_rotation;
  have_hold_ = false;
  last_health_ = InputHealth{false, false, false};
  monitor_.start(now, goal.stopping_distance, goal.timeout, goal.use_rotation);
  cmd_.code = monitor_.code();
  cmd_.finished = false;
  cmd_.message = monitor_.message();
  last_logged_ = StatusCode::RUNNING;
  last_logged_joint_ = -1;
  last_logged_damped_ = false;
  log(LogLevel::INFO, std::string("servo started (") + (use_rotation_ ? "full pose" : "translation") +
                          ", stopping distance " + formatNumber(goal.stopping_distance) + " m, timeout " +
                          formatNumber(goal.timeout) + " s)");
  return StatusCode::RUNNING;
}

void ServoController::stop(const std::string& why_text, StatusCode why)
{
  if (monitor_.active())
  {
    monitor_.finish(why, why_text);
    log(LogLevel::INFO, std::string("servo stopped: ") + toString(why) + ": " + why_text);
  }
  zeroCommand();
  cmd_.code = monitor_.code();
  cmd_.finished = monitor_.finished();
  cmd_.message = monitor_.message();
}

bool ServoController::jointsOk(double now, const Eigen::VectorXd& q, double joint_stamp) const
{
  return q.size() == kin_.numJoints() && q.allFinite() && std::isfinite(joint_stamp) &&
         std::abs(now - joint_stamp) <= params_.measurement_timeout;
}

InputHealth ServoController::checkInputs(const ServoInput& in, std::string* why) const
{
  const double T = params_.measurement_timeout;
  auto fresh = [&](double stamp) { return std::isfinite(stamp) && std::abs(in.now - stamp) <= T; };
  InputHealth h;
  h.joints_ok = jointsOk(in.now, in.q, in.joint_stamp);
  const bool cam_ok = in.T_0_c.matrix().allFinite();
  h.hand_ok = in.hand_valid && in.hand_c.allFinite() && fresh(in.hand_stamp) && cam_ok;
  h.target_ok = in.target_valid && in.target_c.allFinite() && fresh(in.target_stamp);
  if (use_rotation_)
  {
    h.hand_ok = h.hand_ok && in.hand_orientation_c.coeffs().allFinite() &&
                in.hand_orientation_c.norm() > 0.5;
    h.target_ok = h.target_ok && in.target_orientation_c.coeffs().allFinite() &&
                  in.target_orientation_c.norm() > 0.5;
  }
  if (why)
  {
    if (!h.joints_ok)
      *why = in.q.size() != kin_.numJoints()
                 ? "joint state has " + std::to_string(in.q.size()) + " positions, expected " +
                       std::to_string(kin_.numJoints())
                 : "joint state invalid or " + formatNumber(in.now - in.joint_stamp) + " s old";
    else if (!h.hand_ok)
      *why = !in.hand_valid ? std::string("hand not detected")
             : !cam_ok       ? std::string("camera pose T_c^0 invalid")
                             : "hand measurement invalid or " + formatNumber(in.now - in.hand_stamp) + " s old";
    else if (!h.target_ok)
      *why = !in.target_valid ? std::string("target not detected")
                              : "target measurement invalid or " + formatNumber(in.now - in.target_stamp) +
                                    " s old";
  }
  return h;
}

void ServoController::finishStep(const InputHealth& health)
{
  const StatusCode c = monitor_.code();
  cmd_.code = c;
  cmd_.finished = monitor_.finished();
  if (c != StatusCode::RUNNING || !health.ok())
  {
    cmd_.qdot.setZero();
    cmd_.twist.setZero();
    cmd_.message = monitor_.message();
  }
  else
  {
    cmd_.message.clear();
  }
  if (c != last_logged_)
  {
    const LogLevel lvl = c == StatusCode::SUCCESS || c == StatusCode::RUNNING ? LogLevel::INFO
                                                                              : LogLevel::WARN;
    log(lvl, std::string("servo ") + toString(c) + ": " + monitor_.message());
    last_logged_ = c;
  }
  if (cmd_.limited_joint != last_logged_joint_)
  {
    if (cmd_.limited_joint >= 0)
      log(LogLevel::WARN, "joint '" + kin_.joints()[cmd_.limited_joint].name +
                              (cmd_.at_joint_limit ? "' at its position limit, motion into it stopped"
                                                   : "' near its position limit, slowing down"));
    last_logged_joint_ = cmd_.limited_joint;
  }
  const bool damped = cmd_.damping > 0.0;
  if (damped != last_logged_damped_)
  {
    log(damped ? LogLevel::WARN : LogLevel::INFO,
        damped ? "near a singularity (smallest singular value " + formatNumber(cmd_.min_singular_value) +
                     "), damped least squares active"
               : std::string("left the singular region"));
    last_logged_damped_ = damped;
  }
}

const ServoCommand& ServoController::update(const ServoInput& in)
{
  std::string why;
  const InputHealth health = checkInputs(in, &why);
  last_hand_stamp_ = in.hand_stamp;
  last_target_stamp_ = in.target_stamp;
  last_health_ = health;

  cmd_.limited_joint = -1;
  cmd_.at_joint_limit = false;
  cmd_.joint_limit_scale = 1.0;
  cmd_.joint_speed_scale = 1.0;
  cmd_.limit_active = false;

  if (!health.ok())
  {
    zeroCommand();
    cmd_.error_norm = std::numeric_limits<double>::quiet_NaN();
    monitor_.update(in.now, health, true, cmd_.error_norm, 0.0, false);
    finishStep(health);
    if (monitor_.code() != StatusCode::RUNNING && !why.empty())
      cmd_.message += " (" + why + ")";
    return cmd_;
  }

  // --- error and Cartesian command (eq. 5.2) -----------------------------------------------------
  const Eigen::Matrix3d R_0_c = in.T_0_c.linear();
  cmd_.error_c = in.hand_c - in.target_c;
  cmd_.error_norm = cmd_.error_c.norm();
  cmd_.gain = lambda_.value_const(cmd_.error_norm);
  Eigen::Vector3d v = translationLaw(R_0_c, in.hand_c, in.target_c, cmd_.gain);
  saturateNorm(v, params_.max_linear_speed);

  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  if (use_rotation_)
  {
    const Eigen::Matrix3d R_c_h = in.hand_orientation_c.normalized().toRotationMatrix();
    const Eigen::Matrix3d R_c_hd = in.target_orientation_c.normalized().toRotationMatrix();
    cmd_.rotation_error = thetaU(R_c_hd * R_c_h.transpose()).norm();
    w = rotationLaw(R_0_c, R_c_h, R_c_hd, params_.rotation_gain);
  }
  else
  {
    cmd_.rotation_error = 0.0;
    if (params_.orientation_hold_gain > 0.0 || !have_hold_)
    {
      const Eigen::Matrix3d R_0_h = kin_.forward(in.q).linear();
      if (!have_hold_)
      {
        R_0_hold_ = R_0_h;
        have_hold_ = true;
      }
      w = orientationHoldLaw(R_0_h, R_0_hold_, params_.orientation_hold_gain);
    }
  }
  saturateNorm(w, params_.max_angular_speed);
  cmd_.twist << v, w;

  // --- inverse differential kinematics (eq. 5.3, 5.4) --------------------------------------------
  kin_.jacobian(in.q, J_);
  Jd_ = J_;
  pinv_.compute(Jd_);
  u_ = cmd_.twist;
  pinv_.solve(u_, cmd_.qdot);
  cmd_.manipulability = pinv_.manipulability();
  cmd_.min_singular_value = pinv_.minSingularValue();
  cmd_.damping = pinv_.damping();

  // --- joint limits ------------------------------------------------------------------------------
  cmd_.joint_speed_scale = scaleToJointSpeedLimits(cmd_.qdot, max_speeds_);
  qdot_free_ = cmd_.qdot;
  const JointLimitScale jl = jointLimitScale(in.q, cmd_.qdot, kin_.joints(), params_.joint_limit_margin);
  if (jl.scale < 1.0)
    cmd_.qdot *= jl.scale;
  cmd_.joint_limit_scale = jl.scale;
  cmd_.limited_joint = jl.joint;
  cmd_.at_joint_limit = jl.at_bound;
  cmd_.limit_active = jl.scale < 1.0 || cmd_.damping > 0.0;
  std::string limit_reason;
  if (jl.joint >= 0)
  {
    const JointInfo& j = kin_.joints()[jl.joint];
    limit_reason = "joint '" + j.name + "' " + (jl.at_bound ? "at" : "near") + " its position limit (q " +
                   formatNumber(in.q(jl.joint)) + " rad, limits " + formatNumber(j.lower) + " .. " +
                   formatNumber(j.upper) + " rad)";
  }
  else if (cmd_.damping > 0.0)
  {
    limit_reason = "near a singularity (smallest singular value " + formatNumber(cmd_.min_singular_value) +
                   ", manipulability " + formatNumber(cmd_.manipulability) + ")";
  }

  // --- termination -------------------------------------------------------------------------------
  monitor_.update(in.now, health, true, cmd_.error_norm, cmd_.rotation_error, cmd_.limit_active,
                  limit_reason);
  if (monitor_.code() != StatusCode::RUNNING)
    qdot_free_.setZero();
  finishStep(health);
  return cmd_;
}

const ServoCommand& ServoController::hold(double now, const Eigen::VectorXd& q, double joint_stamp)
{
  const double T = params_.measurement_timeout;
  InputHealth health;
  health.joints_ok = jointsOk(now, q, joint_stamp);
  health.hand_ok = last_health_.hand_ok && std::abs(now - last_hand_stamp_) <= T;
  health.target_ok = last_health_.target_ok && std::abs(now - last_target_stamp_) <= T;
  monitor_.update(now, health, false, cmd_.error_norm, cmd_.rotation_error, cmd_.limit_active);
  if (!health.ok() || monitor_.code() != StatusCode::RUNNING)
  {
    zeroCommand();
    finishStep(health);
    return cmd_;
  }
  // Re-apply the position margins at the current q to the held (speed-limited) command.
  const JointLimitScale jl = jointLimitScale(q, qdot_free_, kin_.joints(), params_.joint_limit_margin);
  cmd_.qdot = qdot_free_ * jl.scale;
  cmd_.joint_limit_scale = jl.scale;
  cmd_.limited_joint = jl.joint;
  cmd_.at_joint_limit = jl.at_bound;
  finishStep(health);
  return cmd_;
}

}  // namespace servo
}  // namespace vs_grasping
