// Eye-to-hand PBVS controller of the servo core: measurements in, joint velocities out.
//
// One step (update):  e^c = h^c - g^c;  u0 = [-k R_c^0 e^c ; w^0]  (eq. 5.2, saturated);
//   J = J(q) (KDL);  qdot = J#(q) u0  (SVD pseudo-inverse, damped near singularities, eq. 5.3/5.4);
//   joint speed limits (whole vector scaled);  joint position margins (whole vector slowed,
//   stopped at a bound);  termination (ServoMonitor).
// The caller (servo_node) calls update() on every new measurement (15 Hz camera) and hold()
// on every control tick in between (100 Hz): hold() keeps the last command but zeroes it as soon
// as a measurement becomes stale and re-checks the joint position margins at the current q.
// No ROS types, no clock: every time is passed in as double seconds on the caller's clock.
// Not thread-safe: call update()/hold()/start()/stop() from one thread (the node's control loop).
#pragma once

#include <functional>
#include <limits>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <visp3/vs/vpAdaptiveGain.h>

#include "vs_grasping/arm_kinematics.h"
#include "vs_grasping/damped_pseudo_inverse.h"
#include "vs_grasping/servo_monitor.h"
#include "vs_grasping/servo_params.h"
#include "vs_grasping/servo_status.h"

namespace vs_grasping
{
namespace servo
{

enum class LogLevel
{
  DEBUG,
  INFO,
  WARN,
  ERROR
};
/// Injected logger (rosconsole in the node, a vector in tests); the core never prints.
using Logger = std::function<void(LogLevel, const std::string&)>;

/// One measurement set. Stamps and `now` are seconds on the caller's clock.
struct ServoInput
{
  double now = 0.0;  ///< s, time of this control step
  Eigen::VectorXd q;  ///< joint positions, rad, in ArmKinematics::joints() order
  double joint_stamp = 0.0;  ///< s, time q was measured

  Eigen::Vector3d hand_c = Eigen::Vector3d::Zero();  ///< hand point h, camera optical frame, m
  /// Orientation of the hand_tool frame in the camera optical frame (FULL_POSE only).
  Eigen::Quaterniond hand_orientation_c = Eigen::Quaterniond::Identity();
  /// s, stamp of the hand measurement for the staleness check (now - stamp must not exceed
  /// measurement_timeout). Pass the time the measurement arrived; a capture stamp works only
  /// while camera period + pipeline latency < measurement_timeout (1/15 s + latency < 0.1 s).
  double hand_stamp = 0.0;
  bool hand_valid = true;   ///< false: the tracker reports no hand (markers not seen)

  Eigen::Vector3d target_c = Eigen::Vector3d::Zero();  ///< goal point g, camera optical frame, m
  /// Desired orientation of the hand_tool frame in the camera optical frame (FULL_POSE only).
  Eigen::Quaterniond target_orientation_c = Eigen::Quaterniond::Identity();
  double target_stamp = 0.0;  ///< s, like hand_stamp
  bool target_valid = true;

  /// T_c^0: pose of the camera optical frame in the arm root frame 0, from the (believed)
  /// robot model through the head pan joint (tf). Only its rotation is used by the law.
  Eigen::Isometry3d T_0_c = Eigen::Isometry3d::Identity();
};

/// What one step commands and reports (the node publishes most of it as feedback).
struct ServoCommand
{
  Eigen::VectorXd qdot;  ///< joint velocities to send, rad/s (zero unless RUNNING)
  Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();  ///< u0 [v; w] in frame 0 after saturation, m/s, rad/s
  Eigen::Vector3d error_c = Eigen::Vector3d::Zero();  ///< h - g in the camera frame, m
  double error_norm = std::numeric_limits<double>::quiet_NaN();  ///< |h - g|, m (NaN if unknown)
  double rotation_error = 0.0;  ///< FULL_POSE: angle to the desired orientation, rad
  double gain = 0.0;            ///< k used, 1/s
  double manipulability = 0.0;  ///< sqrt(det(J J^T)) at q
  double min_singular_value = 0.0;
  double damping = 0.0;             ///< DLS lambda used (0 = exact pseudo-inverse)
  double joint_speed_scale = 1.0;   ///< factor from the joint speed limits
  double joint_limit_scale = 1.0;   ///< factor from the joint position margins
  int limited_joint = -1;           ///< joint that set joint_limit_scale < 1, -1 none
  bool at_joint_limit = false;      ///< limited_joint is at its bound (motion into it stopped)
  bool limit_active = false;        ///< a joint margin or the singularity damping is active
  StatusCode code = StatusCode::IDLE;
  bool finished = false;  ///< code is the final result of the run
  std::string message;    ///< human text for code (set when code != RUNNING)
};

class ServoController
{
public:
  /// Validates params (std::invalid_argument naming the field) and the joint speed vector size.
  ServoController(ArmKinematics kinematics, const ServoParams& params);
  /// Builds the chain params.root_link -> params.tip_link from the URDF text.
  static ServoController fromUrdf(const std::string& urdf_xml, const ServoParams& params);

  /// Starts a run; returns RUNNING, or INVALID_GOAL (message()) and stays idle. The orientation
  /// to hold (TRANSLATION) is taken from the first update() after start.
  StatusCode start(double now, const ServoGoal& goal);
  /// Starts with ServoGoal::fromParams(params()).
  StatusCode start(double now) { return start(now, ServoGoal::fromParams(params_)); }
  /// Ends the run (zero command from now on) with `why` as its result, e.g. PREEMPTED.
  void stop(const std::string& why_text = "stopped by the caller",
            StatusCode why = StatusCode::PREEMPTED);

  /// New measurement: recompute the command (Jacobian + SVD + law + limits + termination).
  const ServoCommand& update(const ServoInput& in);
  /// Control tick without a new measurement: the last command, zeroed once the last hand/target
  /// stamps are older than measurement_timeout at `now`, with the joint margins re-applied at
  /// the current q (rad, stamped joint_stamp).
  const ServoCommand& hold(double now, const Eigen::VectorXd& q, double joint_stamp);

  const ServoCommand& command() const { return cmd_; }
  bool active() const { return monitor_.active(); }
  StatusCode code() const { return monitor_.code(); }
  const std::string& message() const { return monitor_.message(); }

  const ArmKinematics& kinematics() const { return kin_; }
  const ServoParams& params() const { return params_; }
  /// Joint speed limits in use, rad/s (URDF or params, times joint_speed_fraction).
  const Eigen::VectorXd& jointSpeedLimits() const { return max_speeds_; }
  void setLogger(Logger logger) { logger_ = std::move(logger); }

private:
  InputHealth checkInputs(const ServoInput& in, std::string* why) const;
  bool jointsOk(double now, const Eigen::VectorXd& q, double joint_stamp) const;
  void zeroCommand();
  void finishStep(const InputHealth& health);
  void log(LogLevel level, const std::string& text) const
  {
    if (logger_)
      logger_(level, text);
  }

  ArmKinematics kin_;
  ServoParams params_;
  ServoGoal goal_;
  ServoMonitor monitor_;
  DampedPseudoInverse pinv_;
  vpAdaptiveGain lambda_;
  Eigen::VectorXd max_speeds_;
  Logger logger_;

  // Per-run state.
  bool use_rotation_ = false;
  bool have_hold_ = false;
  Eigen::Matrix3d R_0_hold_ = Eigen::Matrix3d::Identity();
  double last_hand_stamp_ = 0.0;
  double last_target_stamp_ = 0.0;
  InputHealth last_health_{false, false, false};
  Eigen::VectorXd qdot_free_;  // after speed scaling, before the joint margins (for hold())
  StatusCode last_logged_ = StatusCode::IDLE;
  int last_logged_joint_ = -1;
  bool last_logged_damped_ = false;

  // Workspace.
  Jacobian6 J_;
  Eigen::MatrixXd Jd_;
  Eigen::VectorXd u_;
  ServoCommand cmd_;
};

}  // namespace servo
}  // namespace vs_grasping
