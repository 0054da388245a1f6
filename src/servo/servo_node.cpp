// servo_node: the ROS wiring of the visual servo core (vs_grasping::servo::ServoController).
//
// In:  hand_pose     geometry_msgs/PoseStamped   hand_tool in the camera optical frame (marker tracker)
//      target_point  geometry_msgs/PointStamped  goal point g in the camera optical frame
//      /joint_states sensor_msgs/JointState      arm joint positions (the six chain joints)
//      tf            T_c^0 = root_link <- camera_frame (through the head pan joint)
//      robot_description (param)                 the believed robot model (KDL chain root -> tip)
// Out: arm/joint_velocity_command  sensor_msgs/JointState  rad/s, at ~control_rate while a goal runs
//      servo_status                vs_grasping/ServoStatus  at ~control_rate
//      action visual_servo         vs_grasping/VisualServoAction
//      /diagnostics                "servo_node: servo" (run state and last code: a run that ended
//                                  MARKER_LOST, NO_TARGET, NO_JOINT_STATE, SERVO_TIMEOUT,
//                                  KINEMATIC_LIMIT or INVALID_GOAL is WARN), "servo_node: inputs"
//                                  (hand pose, target and /joint_states ages; the measurements'
//                                  judged only during a run), every ~diagnostics/period s of wall time
//
// Timing (all on the ROS clock, i.e. sim time under use_sim_time): every new hand or target
// message recomputes the command at once (update: Jacobian + SVD + law + limits); a ros::Timer at
// ~control_rate re-sends the held command (hold), which the core zeroes as soon as a
// measurement is older than ~measurement_timeout. Freshness is the time since a message ARRIVED;
// its header stamp (capture time) only has to be within ~max_measurement_latency of its arrival
// (see config/servo.yaml for why).
//
// Threading: one spinner thread runs every subscriber, timer and action callback (goal and
// preempt callbacks, no execute thread), so the controller is only ever touched from that thread.
//
// Parameters: node/servo_node_params.h; message conversions: node/servo_node_conversions.h.
#include <atomic>
#include <csignal>
#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include <actionlib/server/simple_action_server.h>
#include <diagnostic_updater/diagnostic_updater.h>
#include <ros/ros.h>
#include <tf2_ros/transform_listener.h>

#include "node/servo_node_conversions.h"
#include "node/servo_node_params.h"
#include "vs_grasping/format_number.h"

namespace vs_grasping
{
namespace servo
{
namespace node
{
namespace
{
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
using diagnostic_msgs::DiagnosticStatus;

/// The rule of vs_grasping.diagnostics.Limits: age >= error (or none) ERROR, >= warn WARN, else OK.
unsigned char ageLevel(double age, double warn, double error)
{
  if (!std::isfinite(age) || age >= error)
    return DiagnosticStatus::ERROR;
  return age >= warn ? DiagnosticStatus::WARN : DiagnosticStatus::OK;
}

std::atomic<bool> g_sigint{false};
void onSigint(int) { g_sigint = true; }

class ServoNode
{
public:
  using Server = actionlib::SimpleActionServer<vs_grasping::VisualServoAction>;

  ServoNode(ros::NodeHandle& nh, const ServoParams& params, const NodeParams& np, const std::string& urdf)
    : np_(np)
    , ctl_(ServoController::fromUrdf(urdf, params))
    , joints_(ctl_.kinematics().joints())
    , header_rules_{np.camera_frame, np.max_measurement_latency, params.measurement_timeout}
    , tf_listener_(tf_buffer_)
    , server_(nh, "visual_servo", false)
    , diagnostics_(nh, ros::NodeHandle("~"))
  {
    ctl_.setLogger(rosconsoleLogger());
    cmd_pub_ = nh.advertise<sensor_msgs::JointState>("arm/joint_velocity_command", 1);
    status_pub_ = nh.advertise<vs_grasping::ServoStatus>("servo_status", 10);
    // Queues of 1: only the newest measurement matters (a backlog would be evaluated as fresh).
    hand_sub_ = nh.subscribe("hand_pose", 1, &ServoNode::onHand, this, ros::TransportHints().tcpNoDelay());
    target_sub_ = nh.subscribe("target_point", 1, &ServoNode::onTarget, this, ros::TransportHints().tcpNoDelay());
    joint_sub_ = nh.subscribe("/joint_states", 1, &ServoNode::onJoints, this, ros::TransportHints().tcpNoDelay());
    server_.registerGoalCallback([this] { onGoal(); });
    server_.registerPreemptCallback([this] { onPreempt(); });
    timer_ = nh.createTimer(ros::Duration(1.0 / np_.control_rate), &ServoNode::onTick, this);
    // One-shot deadlines re-armed by each hand / target message: when one fires, that input has
    // just become stale and the zero command goes out at once, not at the next control tick.
    const ros::Duration stale_after(params.measurement_timeout + 1e-6);
    hand_deadline_ = nh.createTimer(stale_after, &ServoNode::onDeadline, this, true, false);
    target_deadline_ = nh.createTimer(stale_after, &ServoNode::onDeadline, this, true, false);
    sigint_timer_ = nh.createWallTimer(ros::WallDuration(0.02), &ServoNode::onSigintCheck, this);
    diagnostics_.setHardwareID("vs_grasping");
    diagnostics_.add("servo", this, &ServoNode::diagnoseServo);
    diagnostics_.add("inputs", this, &ServoNode::diagnoseInputs);
    // wall clock: a stopped /clock must not silence the report
    diagnostics_timer_ = nh.createWallTimer(ros::WallDuration(np_.diagnostics_period),
                                            [this](const ros::WallTimerEvent&) { diagnostics_.force_update(); });
    server_.start();

    std::string limits;
    for (int i = 0; i < ctl_.jointSpeedLimits().size(); ++i)
      limits += (i ? " " : "") + formatNumber(ctl_.jointSpeedLimits()(i));
    ROS_INFO("servo_node: chain %s -> %s (%zu joints, speed limits [%s] rad/s), camera frame %s, "
             "gain %g 1/s%s, stopping distance %g m, measurement timeout %g s, control %g Hz",
             params.root_link.c_str(), params.tip_link.c_str(), joints_.names().size(), limits.c_str(),
             np_.camera_frame.c_str(), params.gain, params.adaptive_gain ? " (adaptive)" : "",
             params.stopping_distance, params.measurement_timeout, np_.control_rate);
  }

private:
  static double now() { return ros::Time::now().toSec(); }

  // --- inputs -------------------------------------------------------------------------------------

  void onHand(const geometry_msgs::PoseStamped::ConstPtr& msg)
  {
    in_.hand = toHandMeasurement(*msg, now(), header_rules_);
    if (!in_.hand.valid)
      ROS_WARN_THROTTLE(1.0, "servo_node: hand measurement refused: %s", in_.hand.reject.c_str());
    rearm(hand_deadline_);
    step(true);
  }

  void onTarget(const geometry_msgs::PointStamped::ConstPtr& msg)
  {
    in_.target = toTargetMeasurement(*msg, now(), header_rules_);
    if (!in_.target.valid)
      ROS_WARN_THROTTLE(1.0, "servo_node: target measurement refused: %s", in_.target.reject.c_str());
    rearm(target_deadline_);
    step(true);
  }

  void onJoints(const sensor_msgs::JointState::ConstPtr& msg)
  {
    if (!joints_.read(*msg, in_.q))
      return;
    in_.joint_arrival = now();
  }

  // --- control ------------------------------------------------------------------------------------

  /// One control step: update() on a new measurement, hold() on a timer tick.
  void step(bool measured)
  {
    if (!running_)
      return;
    const double t = now();
    const ServoCommand* c;
    if (measured)
    {
      const Eigen::Isometry3d T_0_c =
          lookupCameraPose(tf_buffer_, ctl_.params().root_link, np_.camera_frame, np_.max_tf_age, t, &in_.tf_problem);
      c = &ctl_.update(toServoInput(t, in_, desired_orientation_, T_0_c));
      if (std::isfinite(c->error_norm))
      {
        last_error_ = c->error_c;
        last_error_norm_ = c->error_norm;
      }
    }
    else
    {
      c = &ctl_.hold(t, in_.q, in_.joint_arrival);
    }
    publishCommand(c->qdot, t);
    const bool changed = c->code != last_code_;
    last_code_ = c->code;
    if (measured || changed)
      publishFeedback(*c);
    if (c->finished)
      finish(*c, t);
    if (changed)
      publishStatus(t);
  }

  void onTick(const ros::TimerEvent&)
  {
    step(false);
    publishStatus(now());
  }

  static void rearm(ros::Timer& t)
  {
    t.stop();
    t.start();
  }

  void onDeadline(const ros::TimerEvent&) { step(false); }

  void onGoal()
  {
    const auto goal = server_.acceptNewGoal();
    const double t = now();
    run_start_ = t;
    last_error_norm_ = kNaN;
    last_error_.setZero();
    ServoGoal g;
    const std::string bad = toServoGoal(*goal, ctl_.params(), g, desired_orientation_);
    StatusCode code = StatusCode::INVALID_GOAL;
    if (bad.empty())
      code = ctl_.start(t, g);
    if (code != StatusCode::RUNNING)
    {
      const std::string msg = bad.empty() ? ctl_.message() : bad;
      if (!bad.empty())  // the core logs its own rejections
        ROS_ERROR("servo_node: goal rejected: %s", msg.c_str());
      server_.setAborted(result(StatusCode::INVALID_GOAL, msg, t), msg);
      last_code_ = StatusCode::INVALID_GOAL;
      last_message_ = msg;
      publishStatus(t);
      return;
    }
    running_ = true;
    last_code_ = StatusCode::RUNNING;
    step(true);  // evaluate the latest measurements at once (zero command if they are stale)
  }

  void onPreempt()
  {
    if (!running_)
      return;
    const bool replaced = server_.isNewGoalAvailable();
    const std::string why = replaced ? "replaced by a new goal" : "cancelled by the client";
    ctl_.stop(why, StatusCode::PREEMPTED);
    const double t = now();
    publishCommand(ctl_.command().qdot, t);  // zero, at once
    running_ = false;
    last_code_ = StatusCode::PREEMPTED;
    last_message_ = why;
    server_.setPreempted(result(StatusCode::PREEMPTED, why, t), why);
    publishStatus(t);
  }

  void finish(const ServoCommand& c, double t)
  {
    running_ = false;
    std::string msg = c.message.empty() ? std::string(describe(c.code)) : c.message;
    msg += inputProblem(c.code, t, in_);
    last_message_ = msg;
    const vs_grasping::VisualServoResult r = result(c.code, msg, t);
    if (c.code == StatusCode::SUCCESS)
      server_.setSucceeded(r, msg);
    else if (c.code == StatusCode::PREEMPTED)
      server_.setPreempted(r, msg);
    else
      server_.setAborted(r, msg);
    ROS_INFO("servo_node: run ended %s after %.2f s: %s", toString(c.code), t - run_start_, msg.c_str());
  }

  // --- outputs ------------------------------------------------------------------------------------

  void publishCommand(const Eigen::VectorXd& qdot, double t)
  {
    cmd_pub_.publish(toVelocityCommand(joints_.names(), qdot, t));
  }

  vs_grasping::VisualServoResult result(StatusCode code, const std::string& msg, double t) const
  {
    return toResult(code, msg, last_error_, last_error_norm_, t - run_start_);
  }

  void publishFeedback(const ServoCommand& c)
  {
    if (!server_.isActive())
      return;
    const std::string msg =
        c.code == StatusCode::RUNNING ? std::string() : c.message + inputProblem(c.code, now(), in_);
    server_.publishFeedback(toFeedback(c, msg));
  }

  void publishStatus(double t)
  {
    const ServoCommand& c = ctl_.command();
    const StatusCode code = running_ ? c.code : last_code_;
    std::string msg = last_message_;
    if (running_)
      msg = c.code == StatusCode::RUNNING ? std::string(describe(code)) : c.message + inputProblem(code, t, in_);
    status_pub_.publish(toStatus(t, np_.camera_frame, running_, code, msg, c, joints_.names(), in_));
  }

  // --- diagnostics (same spinner thread as everything else) --------------------------------------

  void diagnoseServo(diagnostic_updater::DiagnosticStatusWrapper& stat)
  {
    const StatusCode code = running_ ? ctl_.command().code : last_code_;
    const bool failed = !running_ && (code == StatusCode::MARKER_LOST || code == StatusCode::NO_TARGET ||
                                      code == StatusCode::NO_JOINT_STATE || code == StatusCode::SERVO_TIMEOUT ||
                                      code == StatusCode::KINEMATIC_LIMIT || code == StatusCode::INVALID_GOAL);
    stat.summary(failed ? DiagnosticStatus::WARN : DiagnosticStatus::OK,
                 std::string(running_ ? "running: " : "idle, last: ") + toString(code) +
                     (last_message_.empty() || running_ ? "" : " (" + last_message_ + ")"));
    stat.add("active", running_ ? "true" : "false");
    stat.add("code", toString(code));
    stat.add("error_norm (m)", formatNumber(last_error_norm_));
    stat.add("manipulability", formatNumber(ctl_.command().manipulability));
  }

  void diagnoseInputs(diagnostic_updater::DiagnosticStatusWrapper& stat)
  {
    const double t = now();
    const double hand = t - in_.hand.arrival, target = t - in_.target.arrival, joints = t - in_.joint_arrival;
    const unsigned char lj = ageLevel(joints, np_.joint_state_age_warn, np_.joint_state_age_error);
    unsigned char level = lj;
    std::string msg = lj ? "joint_states: none for " + formatNumber(joints) + " s" : "";
    if (running_)  // idle, the hand may rightly be out of view
    {
      for (const auto& in : {std::make_pair("hand_pose", hand), std::make_pair("target_point", target)})
      {
        const unsigned char l = ageLevel(in.second, np_.hand_pose_age_warn, np_.hand_pose_age_error);
        if (l)
          msg += std::string(msg.empty() ? "" : "; ") + in.first + ": none for " + formatNumber(in.second) + " s";
        level = std::max(level, l);
      }
    }
    stat.summary(level, msg.empty() ? std::string(running_ ? "inputs fresh" : "joint_states fresh (idle)") : msg);
    stat.add("hand_pose age (s)", formatNumber(hand));
    stat.add("target_point age (s)", formatNumber(target));
    stat.add("joint_states age (s)", formatNumber(joints));
    stat.add("hand latency (s)", formatNumber(in_.hand.latency));
    stat.add("target latency (s)", formatNumber(in_.target.latency));
  }

  /// SIGINT (roslaunch shutdown, Ctrl-C): zero the arm, end the goal, then shut down. Wall clock,
  /// so it works even when /clock has stopped.
  void onSigintCheck(const ros::WallTimerEvent&)
  {
    if (!g_sigint)
      return;
    if (running_)
    {
      ctl_.stop("servo_node shutting down", StatusCode::PREEMPTED);
      const double t = now();
      publishCommand(ctl_.command().qdot, t);
      running_ = false;
      last_code_ = StatusCode::PREEMPTED;
      last_message_ = "servo_node shutting down";
      server_.setAborted(result(StatusCode::PREEMPTED, last_message_, t), last_message_);
      ros::WallDuration(0.05).sleep();  // let the zero command leave
    }
    ros::shutdown();
  }

  NodeParams np_;
  ServoController ctl_;
  ChainJointReader joints_;
  HeaderRules header_rules_;
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;
  Server server_;
  ros::Publisher cmd_pub_, status_pub_;
  ros::Subscriber hand_sub_, target_sub_, joint_sub_;
  ros::Timer timer_, hand_deadline_, target_deadline_;
  ros::WallTimer sigint_timer_, diagnostics_timer_;
  diagnostic_updater::Updater diagnostics_;

  NodeInputs in_;
  Eigen::Quaterniond desired_orientation_ = Eigen::Quaterniond::Identity();

  bool running_ = false;
  double run_start_ = 0.0;
  StatusCode last_code_ = StatusCode::IDLE;
  std::string last_message_ = describe(StatusCode::IDLE);
  Eigen::Vector3d last_error_ = Eigen::Vector3d::Zero();
  double last_error_norm_ = kNaN;
};

}  // namespace
}  // namespace node
}  // namespace servo
}  // namespace vs_grasping

int main(int argc, char** argv)
{
  ros::init(argc, argv, "servo_node", ros::init_options::NoSigintHandler);
  std::signal(SIGINT, vs_grasping::servo::node::onSigint);
  ros::NodeHandle nh, pnh("~");
  using namespace vs_grasping::servo;
  using namespace vs_grasping::servo::node;
  ServoParams params;
  NodeParams np;
  std::string urdf;
  try
  {
    readParams(pnh, params, np);
    if (!nh.getParam("robot_description", urdf) || urdf.empty())
      throw std::invalid_argument("parameter '" + nh.resolveName("robot_description") +
                                  "' (the believed robot model, URDF XML) is not set");
  }
  catch (const std::exception& e)
  {
    ROS_FATAL("servo_node: %s", e.what());
    return 1;
  }
  std::unique_ptr<ServoNode> node;
  try
  {
    node = std::make_unique<ServoNode>(nh, params, np, urdf);
  }
  catch (const std::exception& e)
  {
    ROS_FATAL("servo_node: cannot build the servo controller: %s", e.what());
    return 1;
  }
  ros::spin();
  return 0;
}
