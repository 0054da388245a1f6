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
#include <atomic>
#include <csignal>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <actionlib/server/simple_action_server.h>
#include <geometry_msgs/PointStamped.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/JointState.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <vs_grasping/ServoStatus.h>
#include <vs_grasping/VisualServoAction.h>

#include "vs_grasping/servo_controller.h"

namespace vs_grasping
{
namespace servo
{
namespace
{
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string num(double v)
{
  std::ostringstream os;
  os << v;
  return os.str();
}

// ------------------------------------------------------------------------------------------------
// Parameters
// ------------------------------------------------------------------------------------------------

/// Node-only settings (the core's are in ServoParams). Units in the comments and in config/servo.yaml.
struct NodeParams
{
  std::string camera_frame = "camera_rgb_optical_frame";  ///< frame of hand_pose and target_point
  double control_rate = 100.0;             ///< Hz, command and status rate (Kinova driver: 100)
  double max_measurement_latency = 0.25;   ///< s, arrival - header stamp above this: message rejected
  double max_tf_age = 0.5;                 ///< s, T_c^0 from tf older than this: camera pose invalid

  std::string validate() const
  {
    auto bad = [](const char* field, double v, const char* must, const char* unit) {
      return std::string("servo_node parameter '") + field + "' = " + num(v) +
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
    return std::string();
  }
};

/// Reads private parameters once; a present parameter of the wrong type, or an unknown key,
/// throws std::invalid_argument naming it (a typo must not silently leave a default in place).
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
      std::string key = n.substr(prefix.size());
      key = key.substr(0, key.find('/'));
      if (!known_.count(key))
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
  r.rejectUnknown();
  // The run's mode comes from each goal (use_rotation); ServoParams::mode is not a node parameter.
  std::string e = p.validate();
  if (e.empty())
    e = n.validate();
  if (e.empty() && p.measurement_timeout < 1.0 / n.control_rate)
    e = "servo parameter 'measurement_timeout' = " + num(p.measurement_timeout) +
        " s is shorter than one control period (1/control_rate = " + num(1.0 / n.control_rate) + " s)";
  if (!e.empty())
    throw std::invalid_argument(e);
}

// ------------------------------------------------------------------------------------------------
// The node
// ------------------------------------------------------------------------------------------------

/// Last message of one measured input. `arrival` is when it was received (ROS clock, s): the
/// staleness clock. `valid` false: it arrived but was unusable (reason in `reject`).
struct Measurement
{
  double arrival = -kInf;
  double latency = kNaN;  ///< s, arrival - header stamp
  bool valid = false;
  std::string reject;     ///< why the last message was refused, empty if accepted
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

std::atomic<bool> g_sigint{false};
void onSigint(int) { g_sigint = true; }

class ServoNode
{
public:
  using Server = actionlib::SimpleActionServer<vs_grasping::VisualServoAction>;

  ServoNode(ros::NodeHandle& nh, const ServoParams& params, const NodeParams& np, const std::string& urdf)
    : np_(np)
    , ctl_(ServoController::fromUrdf(urdf, params))
    , tf_listener_(tf_buffer_)
    , server_(nh, "visual_servo", false)
  {
    ctl_.setLogger([](LogLevel level, const std::string& text) {
      switch (level)
      {
        case LogLevel::DEBUG: ROS_DEBUG_NAMED("servo", "%s", text.c_str()); break;
        case LogLevel::INFO: ROS_INFO_NAMED("servo", "%s", text.c_str()); break;
        case LogLevel::WARN: ROS_WARN_NAMED("servo", "%s", text.c_str()); break;
        case LogLevel::ERROR: ROS_ERROR_NAMED("servo", "%s", text.c_str()); break;
      }
    });
    const auto& joints = ctl_.kinematics().joints();
    for (const JointInfo& j : joints)
      joint_names_.push_back(j.name);
    q_.resize(0);
    desired_orientation_ = Eigen::Quaterniond::Identity();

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
    server_.start();

    std::string limits;
    for (int i = 0; i < ctl_.jointSpeedLimits().size(); ++i)
      limits += (i ? " " : "") + num(ctl_.jointSpeedLimits()(i));
    ROS_INFO("servo_node: chain %s -> %s (%zu joints, speed limits [%s] rad/s), camera frame %s, "
             "gain %g 1/s%s, stopping distance %g m, measurement timeout %g s, control %g Hz",
             params.root_link.c_str(), params.tip_link.c_str(), joints.size(), limits.c_str(),
             np_.camera_frame.c_str(), params.gain, params.adaptive_gain ? " (adaptive)" : "",
             params.stopping_distance, params.measurement_timeout, np_.control_rate);
  }

private:
  static double now() { return ros::Time::now().toSec(); }

  // --- inputs -------------------------------------------------------------------------------------

  /// Common checks of a camera-frame measurement; returns the rejection reason or "".
  std::string checkHeader(const std_msgs::Header& h, double arrival, const char* what) const
  {
    if (h.frame_id != np_.camera_frame)
      return std::string(what) + " frame_id '" + h.frame_id + "' is not the camera frame '" + np_.camera_frame + "'";
    if (h.stamp.isZero())
      return std::string(what) + " header.stamp is 0 (its age is unknown)";
    const double latency = arrival - h.stamp.toSec();
    if (latency > np_.max_measurement_latency)
      return std::string(what) + " captured " + num(latency) + " s before it arrived > max_measurement_latency " +
             num(np_.max_measurement_latency) + " s";
    if (latency < -ctl_.params().measurement_timeout)
      return std::string(what) + " stamped " + num(-latency) + " s in the future (clock mismatch?)";
    return std::string();
  }

  void onHand(const geometry_msgs::PoseStamped::ConstPtr& msg)
  {
    const double t = now();
    Measurement m;
    m.arrival = t;
    m.latency = t - msg->header.stamp.toSec();
    const auto& p = msg->pose.position;
    const auto& o = msg->pose.orientation;
    m.p = Eigen::Vector3d(p.x, p.y, p.z);
    m.q = Eigen::Quaterniond(o.w, o.x, o.y, o.z);
    m.reject = checkHeader(msg->header, t, "hand pose");
    if (m.reject.empty() && !m.p.allFinite())
      m.reject = "hand position is not finite (hand not detected)";
    m.valid = m.reject.empty();
    if (!m.valid)
      ROS_WARN_THROTTLE(1.0, "servo_node: hand measurement refused: %s", m.reject.c_str());
    hand_ = m;
    rearm(hand_deadline_);
    step(true);
  }

  void onTarget(const geometry_msgs::PointStamped::ConstPtr& msg)
  {
    const double t = now();
    Measurement m;
    m.arrival = t;
    m.latency = t - msg->header.stamp.toSec();
    m.p = Eigen::Vector3d(msg->point.x, msg->point.y, msg->point.z);
    m.reject = checkHeader(msg->header, t, "target point");
    if (m.reject.empty() && !m.p.allFinite())
      m.reject = "target point is not finite (target not detected)";
    m.valid = m.reject.empty();
    if (!m.valid)
      ROS_WARN_THROTTLE(1.0, "servo_node: target measurement refused: %s", m.reject.c_str());
    target_ = m;
    rearm(target_deadline_);
    step(true);
  }

  void onJoints(const sensor_msgs::JointState::ConstPtr& msg)
  {
    // Other publishers may put other joints on /joint_states: use only messages with the whole chain.
    if (joint_index_.size() != joint_names_.size() || !indexMatches(*msg))
    {
      std::vector<size_t> idx;
      for (const std::string& name : joint_names_)
      {
        size_t k = 0;
        while (k < msg->name.size() && msg->name[k] != name)
          ++k;
        if (k == msg->name.size())
          return;
        idx.push_back(k);
      }
      joint_index_ = idx;
    }
    Eigen::VectorXd q(joint_names_.size());
    for (size_t i = 0; i < joint_index_.size(); ++i)
    {
      if (joint_index_[i] >= msg->position.size())
        return;
      q(i) = msg->position[joint_index_[i]];
    }
    q_ = q;
    joint_arrival_ = now();
  }

  bool indexMatches(const sensor_msgs::JointState& msg) const
  {
    for (size_t i = 0; i < joint_index_.size(); ++i)
      if (joint_index_[i] >= msg.name.size() || msg.name[joint_index_[i]] != joint_names_[i])
        return false;
    return true;
  }

  /// T_c^0 from tf (believed model), or NaN with the reason in *why.
  Eigen::Isometry3d cameraPose(double t, std::string* why)
  {
    Eigen::Isometry3d T;
    T.matrix().setConstant(kNaN);
    try
    {
      const geometry_msgs::TransformStamped tf =
          tf_buffer_.lookupTransform(ctl_.params().root_link, np_.camera_frame, ros::Time(0));
      const double age = t - tf.header.stamp.toSec();
      if (!tf.header.stamp.isZero() && age > np_.max_tf_age)
      {
        *why = "tf " + ctl_.params().root_link + " <- " + np_.camera_frame + " is " + num(age) +
               " s old > max_tf_age " + num(np_.max_tf_age) + " s";
        return T;
      }
      const auto& r = tf.transform.rotation;
      const auto& p = tf.transform.translation;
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
      ServoInput in;
      in.now = t;
      in.q = q_;
      in.joint_stamp = joint_arrival_;
      in.hand_c = hand_.p;
      in.hand_orientation_c = hand_.q;
      in.hand_stamp = hand_.arrival;
      in.hand_valid = hand_.valid;
      in.target_c = target_.p;
      in.target_orientation_c = desired_orientation_;
      in.target_stamp = target_.arrival;
      in.target_valid = target_.valid;
      in.T_0_c = cameraPose(t, &tf_problem_);
      c = &ctl_.update(in);
      if (std::isfinite(c->error_norm))
      {
        last_error_ = c->error_c;
        last_error_norm_ = c->error_norm;
      }
    }
    else
    {
      c = &ctl_.hold(t, q_, joint_arrival_);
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
    ServoGoal g = ServoGoal::fromParams(ctl_.params());
    if (goal->stopping_distance != 0.0)
      g.stopping_distance = goal->stopping_distance;
    if (goal->timeout != 0.0)
      g.timeout = goal->timeout;
    g.use_rotation = goal->use_rotation;
    std::string bad;
    if (g.use_rotation)
    {
      const auto& o = goal->desired_orientation;
      const Eigen::Quaterniond qd(o.w, o.x, o.y, o.z);
      if (!qd.coeffs().allFinite() || std::abs(qd.norm() - 1.0) > 1e-3)
        bad = "servo goal field 'desired_orientation' has norm " + num(qd.norm()) +
              ": a use_rotation goal needs a unit quaternion (hand_tool orientation in the camera frame)";
      else
        desired_orientation_ = qd;
    }
    StatusCode code = StatusCode::INVALID_GOAL;
    if (bad.empty())
      code = ctl_.start(t, g);
    if (code != StatusCode::RUNNING)
    {
      const std::string msg = bad.empty() ? ctl_.message() : bad;
      if (!bad.empty())  // the core logs its own rejections
        ROS_ERROR("servo_node: goal rejected: %s", msg.c_str());
      vs_grasping::VisualServoResult r = result(StatusCode::INVALID_GOAL, msg, t);
      server_.setAborted(r, msg);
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
    msg += inputProblem(c.code, t);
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

  /// The node's reason for a stale/invalid input, appended to the core's message.
  std::string inputProblem(StatusCode code, double t) const
  {
    auto stale = [&](const Measurement& m, const char* topic) {
      if (!m.reject.empty())
        return " [" + m.reject + "]";
      if (!std::isfinite(m.arrival))
        return std::string(" [no ") + topic + " received]";
      return std::string(" [last ") + topic + " arrived " + num(t - m.arrival) + " s ago]";
    };
    if (code == StatusCode::MARKER_LOST)
      return tf_problem_.empty() || !hand_.reject.empty() ? stale(hand_, "hand_pose") : " [" + tf_problem_ + "]";
    if (code == StatusCode::NO_TARGET)
      return stale(target_, "target_point");
    if (code == StatusCode::NO_JOINT_STATE)
      return q_.size() == 0 ? std::string(" [no /joint_states with the joints of the chain]")
                            : " [last /joint_states arrived " + num(t - joint_arrival_) + " s ago]";
    return std::string();
  }

  // --- outputs ------------------------------------------------------------------------------------

  void publishCommand(const Eigen::VectorXd& qdot, double t)
  {
    sensor_msgs::JointState m;
    m.header.stamp = ros::Time(t);
    m.name = joint_names_;
    m.velocity.assign(qdot.data(), qdot.data() + qdot.size());
    cmd_pub_.publish(m);
  }

  vs_grasping::VisualServoResult result(StatusCode code, const std::string& msg, double t) const
  {
    vs_grasping::VisualServoResult r;
    r.code = static_cast<int8_t>(code);
    r.code_name = toString(code);
    r.message = msg;
    r.final_error_vector.x = last_error_.x();
    r.final_error_vector.y = last_error_.y();
    r.final_error_vector.z = last_error_.z();
    r.final_error = last_error_norm_;
    r.duration = t - run_start_;
    return r;
  }

  void publishFeedback(const ServoCommand& c)
  {
    if (!server_.isActive())
      return;
    vs_grasping::VisualServoFeedback f;
    f.code = static_cast<int8_t>(c.code);
    f.message = c.code == StatusCode::RUNNING ? std::string() : c.message + inputProblem(c.code, now());
    f.error.x = c.error_c.x();
    f.error.y = c.error_c.y();
    f.error.z = c.error_c.z();
    f.error_norm = c.error_norm;
    f.rotation_error = c.rotation_error;
    f.manipulability = c.manipulability;
    server_.publishFeedback(f);
  }

  void publishStatus(double t)
  {
    const ServoCommand& c = ctl_.command();
    vs_grasping::ServoStatus s;
    s.header.stamp = ros::Time(t);
    s.header.frame_id = np_.camera_frame;
    s.active = running_;
    const StatusCode code = running_ ? c.code : last_code_;
    s.code = static_cast<int8_t>(code);
    s.code_name = toString(code);
    if (!running_)
      s.message = last_message_;
    else
      s.message = c.code == StatusCode::RUNNING ? std::string(describe(code)) : c.message + inputProblem(code, t);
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
    s.limited_joint = c.limited_joint >= 0 ? joint_names_[c.limited_joint] : std::string();
    s.at_joint_limit = c.at_joint_limit;
    s.hand_age = t - hand_.arrival;
    s.target_age = t - target_.arrival;
    s.hand_latency = hand_.latency;
    s.target_latency = target_.latency;
    s.joint_names = joint_names_;
    s.velocity.assign(c.qdot.data(), c.qdot.data() + c.qdot.size());
    status_pub_.publish(s);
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
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;
  Server server_;
  ros::Publisher cmd_pub_, status_pub_;
  ros::Subscriber hand_sub_, target_sub_, joint_sub_;
  ros::Timer timer_, hand_deadline_, target_deadline_;
  ros::WallTimer sigint_timer_;

  std::vector<std::string> joint_names_;
  std::vector<size_t> joint_index_;
  Eigen::VectorXd q_;
  double joint_arrival_ = -kInf;
  Measurement hand_, target_;
  std::string tf_problem_;
  Eigen::Quaterniond desired_orientation_;

  bool running_ = false;
  double run_start_ = 0.0;
  StatusCode last_code_ = StatusCode::IDLE;
  std::string last_message_ = describe(StatusCode::IDLE);
  Eigen::Vector3d last_error_ = Eigen::Vector3d::Zero();
  double last_error_norm_ = kNaN;
};

}  // namespace
}  // namespace servo
}  // namespace vs_grasping

int main(int argc, char** argv)
{
  ros::init(argc, argv, "servo_node", ros::init_options::NoSigintHandler);
  std::signal(SIGINT, vs_grasping::servo::onSigint);
  ros::NodeHandle nh, pnh("~");
  using namespace vs_grasping::servo;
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
