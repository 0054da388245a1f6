// Servo core: parameter validation, damped SVD pseudo-inverse, PBVS law (ViSP algebra),
// limits, termination monitor and the controller that ties them together.
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <visp3/core/vpColVector.h>
#include <visp3/core/vpRotationMatrix.h>
#include <visp3/core/vpThetaUVector.h>

#include "vs_grasping/servo_controller.h"
#include "vs_grasping/servo_law.h"

namespace vs_grasping
{
namespace servo
{

// ------------------------------------------------------------------------------------------------
// Parameters
// ------------------------------------------------------------------------------------------------
namespace
{
std::string num(double v)
{
  std::ostringstream os;
  os << v;
  return os.str();
}

// Returns a message when !(ok), naming the field, its value, the rule and the unit.
std::string rule(bool ok, const char* what, const char* field, double value, const char* must,
                 const char* unit)
{
  if (ok)
    return std::string();
  return std::string(what) + " '" + field + "' = " + num(value) + " is out of range: must be " + must +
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

std::string ServoGoal::validate() const
{
  const char* G = "servo goal field";
  std::string e = rule(stopping_distance > 0.0 && std::isfinite(stopping_distance), G,
                       "stopping_distance", stopping_distance, "> 0", "m");
  if (e.empty())
    e = rule(timeout > 0.0 && !std::isnan(timeout), G, "timeout", timeout, "> 0", "s");
  return e;
}

// ------------------------------------------------------------------------------------------------
// Damped SVD pseudo-inverse
// ------------------------------------------------------------------------------------------------
double dampingForSingularValue(double s_min, double threshold, double max_damping)
{
  if (!(s_min < threshold) || threshold <= 0.0)
    return 0.0;
  const double r = std::max(0.0, s_min) / threshold;
  return max_damping * std::sqrt(std::max(0.0, 1.0 - r * r));
}

void DampedPseudoInverse::compute(const Eigen::MatrixXd& J)
{
  svd_.compute(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& s = svd_.singularValues();
  const Eigen::Index k = s.size();
  s_min_ = k > 0 ? s(k - 1) : 0.0;
  lambda_ = dampingForSingularValue(s_min_, threshold_, max_damping_);
  const double lambda2 = lambda_ * lambda_;
  // Rank tolerance for the exact pseudo-inverse (Eigen's default for JacobiSVD).
  const double tol = (k > 0 ? s(0) : 0.0) * std::max(J.rows(), J.cols()) *
                     Eigen::NumTraits<double>::epsilon();
  inv_s_.resize(k);
  manipulability_ = (J.rows() <= J.cols()) ? 1.0 : 0.0;
  for (Eigen::Index i = 0; i < k; ++i)
  {
    const double si = s(i);
    if (J.rows() <= J.cols())
      manipulability_ *= si;
    if (lambda2 > 0.0)
      inv_s_(i) = si / (si * si + lambda2);
    else
      inv_s_(i) = si > tol ? 1.0 / si : 0.0;
  }
}

void DampedPseudoInverse::solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const
{
  tmp_.noalias() = svd_.matrixU().transpose() * b;
  tmp_.array() *= inv_s_.array();
  x.noalias() = svd_.matrixV() * tmp_;
}

Eigen::MatrixXd DampedPseudoInverse::matrix() const
{
  return svd_.matrixV() * inv_s_.asDiagonal() * svd_.matrixU().transpose();
}

// ------------------------------------------------------------------------------------------------
// Control law (ViSP algebra) and limits
// ------------------------------------------------------------------------------------------------
namespace
{
vpRotationMatrix toVisp(const Eigen::Matrix3d& R)
{
  vpRotationMatrix V;
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 3; ++c)
      V[r][c] = R(r, c);
  return V;
}
vpColVector toVisp(const Eigen::Vector3d& v)
{
  vpColVector V(3);
  V[0] = v(0);
  V[1] = v(1);
  V[2] = v(2);
  return V;
}
Eigen::Vector3d toEigen(const vpColVector& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }
Eigen::Vector3d toEigen(const vpThetaUVector& v) { return Eigen::Vector3d(v[0], v[1], v[2]); }
}  // namespace

Eigen::Vector3d translationLaw(const Eigen::Matrix3d& R_0_c, const Eigen::Vector3d& h_c,
                               const Eigen::Vector3d& g_c, double gain)
{
  const vpColVector e_c = toVisp(h_c) - toVisp(g_c);  // s - s*, camera frame, m
  const vpColVector v_0 = -gain * (toVisp(R_0_c) * e_c);
  return toEigen(v_0);
}

Eigen::Vector3d thetaU(const Eigen::Matrix3d& R)
{
  return toEigen(vpThetaUVector(toVisp(R)));
}

Eigen::Vector3d rotationLaw(const Eigen::Matrix3d& R_0_c, const Eigen::Matrix3d& R_c_h,
                            const Eigen::Matrix3d& R_c_hd, double gain)
{
  // Rotation that takes the current hand orientation to the desired one, camera frame.
  const vpRotationMatrix R_err_c = toVisp(R_c_hd) * toVisp(R_c_h).inverse();
  const vpThetaUVector tu_c(R_err_c);
  const vpColVector w_0 = gain * (toVisp(R_0_c) * vpColVector(tu_c));
  return toEigen(w_0);
}

Eigen::Vector3d orientationHoldLaw(const Eigen::Matrix3d& R_0_h, const Eigen::Matrix3d& R_0_hold,
                                   double gain)
{
  const vpThetaUVector tu_0(toVisp(R_0_hold) * toVisp(R_0_h).inverse());
  return gain * toEigen(tu_0);
}

double saturateNorm(Eigen::Vector3d& v, double max_norm)
{
  const double n = v.norm();
  if (n > max_norm && n > 0.0)
  {
    const double s = max_norm / n;
    v *= s;
    return s;
  }
  return 1.0;
}

double scaleToJointSpeedLimits(Eigen::VectorXd& qdot, const Eigen::VectorXd& max_speeds)
{
  double s = 1.0;
  for (Eigen::Index i = 0; i < qdot.size(); ++i)
  {
    const double a = std::abs(qdot(i));
    if (a * s > max_speeds(i))
      s = max_speeds(i) / a;
  }
  if (s < 1.0)
    qdot *= s;
  return s;
}

JointLimitScale jointLimitScale(const Eigen::VectorXd& q, const Eigen::VectorXd& qdot,
                                const std::vector<JointInfo>& joints, double margin)
{
  JointLimitScale out;
  for (size_t i = 0; i < joints.size(); ++i)
  {
    const JointInfo& j = joints[i];
    if (j.continuous || qdot(i) == 0.0)
      continue;
    double d;  // distance to the bound the joint moves towards, rad
    if (qdot(i) > 0.0 && std::isfinite(j.upper))
      d = j.upper - q(i);
    else if (qdot(i) < 0.0 && std::isfinite(j.lower))
      d = q(i) - j.lower;
    else
      continue;
    double f;
    if (d <= 0.0)
      f = 0.0;
    else if (margin <= 0.0 || d >= margin)
      f = 1.0;
    else
      f = d / margin;
    if (f < out.scale)
    {
      out.scale = f;
      out.joint = static_cast<int>(i);
      out.at_bound = (d <= 0.0);
    }
  }
  return out;
}

// ------------------------------------------------------------------------------------------------
// Termination monitor
// ------------------------------------------------------------------------------------------------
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

StatusCode ServoMonitor::update(double now, const InputHealth& health, bool measured,
                                double error_norm, double rotation_error, bool limit_active,
                                const std::string& limit_reason)
{
  if (!started_ || finished_)
    return code_;
  if (now - t_start_ > timeout_)
  {
    finish(StatusCode::SERVO_TIMEOUT, "no success after " + num(timeout_) + " s (best error " +
                                          num(best_error_) + " m)");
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
      finish(c, std::string(describe(c)) + " for " + num(now - lost_since_) + " s, aborted");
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
    finish(StatusCode::SUCCESS, "error " + num(error_norm) + " m < stopping distance " +
                                    num(stopping_distance_) + " m");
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
             "error stuck at " + num(error_norm) + " m for " + num(now - t_progress_) + " s: " +
                 (limit_reason.empty() ? std::string("against a joint limit or singularity")
                                       : limit_reason));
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

// ------------------------------------------------------------------------------------------------
// Controller
// ------------------------------------------------------------------------------------------------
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
                          ", stopping distance " + num(goal.stopping_distance) + " m, timeout " +
                          num(goal.timeout) + " s)");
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
                 : "joint state invalid or " + num(in.now - in.joint_stamp) + " s old";
    else if (!h.hand_ok)
      *why = !in.hand_valid ? std::string("hand not detected")
             : !cam_ok       ? std::string("camera pose T_c^0 invalid")
                             : "hand measurement invalid or " + num(in.now - in.hand_stamp) + " s old";
    else if (!h.target_ok)
      *why = !in.target_valid ? std::string("target not detected")
                              : "target measurement invalid or " + num(in.now - in.target_stamp) +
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
        damped ? "near a singularity (smallest singular value " + num(cmd_.min_singular_value) +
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
                   num(in.q(jl.joint)) + " rad, limits " + num(j.lower) + " .. " + num(j.upper) + " rad)";
  }
  else if (cmd_.damping > 0.0)
  {
    limit_reason = "near a singularity (smallest singular value " + num(cmd_.min_singular_value) +
                   ", manipulability " + num(cmd_.manipulability) + ")";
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
