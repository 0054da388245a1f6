// Closed-loop tests of the servo core on a kinematic plant: the "true" arm integrates the
// commanded joint velocities at 100 Hz; the camera measures h (true hand point) and g in its
// optical frame at 15 Hz (optionally delivered after a pipeline latency); the controller is
// updated on each delivered measurement and held (hold()) on the ticks in between. The controller
// believes a robot model that may carry an arm mount error: it only enters T_c^0.
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <deque>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "vs_grasping/servo_controller.h"
#include "vs_grasping/servo_law.h"

using namespace vs_grasping::servo;

namespace
{
std::string loadModel(const std::string& name)
{
  const std::string path = std::string(VS_GRASPING_TEST_URDF_DIR) + "/" + name + ".urdf";
  std::ifstream f(path);
  if (!f)
    throw std::runtime_error("test URDF missing: " + path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// T_c^0 (camera optical frame in the arm root frame) of a model, head pan at `pan` rad.
Eigen::Isometry3d cameraInArmRoot(const std::string& urdf, double pan = 0.0)
{
  const Eigen::Isometry3d T_b_0 = framePose(urdf, "base_link", "j2s6s300_link_base");
  const Eigen::Isometry3d T_b_c =
      framePose(urdf, "base_link", "camera_rgb_optical_frame", {{"head_pan_joint", pan}});
  return T_b_0.inverse() * T_b_c;
}

// The simulated truth: arm kinematics and camera placement of the true model.
struct World
{
  std::string urdf_true;
  ArmKinematics arm;
  Eigen::Isometry3d T_c_0;  // true arm root in the camera frame

  explicit World(double pan = 0.0)
    : urdf_true(loadModel("mbot_kinova_true")), arm(urdf_true), T_c_0(cameraInArmRoot(urdf_true, pan).inverse())
  {
  }
  Eigen::Vector3d hand_c(const Eigen::VectorXd& q) const { return T_c_0 * arm.forward(q).translation(); }
  Eigen::Matrix3d handRot_c(const Eigen::VectorXd& q) const { return T_c_0.linear() * arm.forward(q).linear(); }
};

struct SimOptions
{
  double latency = 0.0;      // s, camera capture -> measurement delivered to the controller
  double duration = 10.0;    // s
  double dropout_from = -1;  // s, the hand is not seen in [dropout_from, dropout_to)
  double dropout_to = -1;
  bool use_rotation = false;
  Eigen::Matrix3d R_c_hd = Eigen::Matrix3d::Identity();  // desired hand orientation, camera frame
};

struct SimResult
{
  StatusCode code = StatusCode::IDLE;
  double time = 0.0;          // s until the controller finished
  int updates = 0;            // measurements evaluated
  int ticks = 0;              // 100 Hz control ticks
  double final_error = 0.0;   // true |h - g| at the end, m
  double final_rotation = 0.0;  // true rotation error at the end, rad
  double max_increase = 0.0;  // largest increase of the measured error between updates, m
  double max_joint_speed_ratio = 0.0;  // max |qdot_i| / limit_i
  double max_linear_speed = 0.0;       // m/s of the true hand point
  double update_us_mean = 0.0, update_us_max = 0.0;
  std::vector<double> errors;  // measured error at each update
  Eigen::VectorXd q;
};

SimResult simulate(const World& w, ServoController& ctl, Eigen::VectorXd q, const Eigen::Vector3d& g_c,
                   const Eigen::Isometry3d& T_0_c_believed, const SimOptions& opt)
{
  const double dt = 0.01, frame = 1.0 / 15.0;
  SimResult r;
  ServoGoal goal = ServoGoal::fromParams(ctl.params());
  goal.use_rotation = opt.use_rotation;
  if (ctl.start(0.0, goal) != StatusCode::RUNNING)
    throw std::runtime_error("start failed: " + ctl.message());
  struct Meas
  {
    double deliver;
    Eigen::Vector3d h;
    Eigen::Matrix3d R;
    bool seen;
  };
  std::deque<Meas> pending;
  int next_frame = 0;
  double sum_us = 0.0;
  const int n_ticks = static_cast<int>(std::lround(opt.duration / dt));
  for (int i = 0; i <= n_ticks; ++i)
  {
    const double t = i * dt;
    if (t + 1e-9 >= next_frame * frame)  // the camera captures a frame at this tick
    {
      const bool seen = !(t >= opt.dropout_from && t < opt.dropout_to);
      pending.push_back({t + opt.latency, w.hand_c(q), w.handRot_c(q), seen});
      ++next_frame;
    }
    const ServoCommand* c;
    if (!pending.empty() && pending.front().deliver <= t + 1e-9)
    {
      const Meas m = pending.front();
      pending.pop_front();
      ServoInput in;
      in.now = t;
      in.q = q;
      in.joint_stamp = t;
      in.hand_c = m.h;
      in.hand_orientation_c = Eigen::Quaterniond(m.R);
      in.hand_stamp = t;  // arrival time (see ServoInput): staleness = time since it arrived
      in.hand_valid = m.seen;
      in.target_c = g_c;
      in.target_orientation_c = Eigen::Quaterniond(opt.R_c_hd);
      in.target_stamp = t;
      in.T_0_c = T_0_c_believed;
      const auto t0 = std::chrono::steady_clock::now();
      c = &ctl.update(in);
      const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      sum_us += us;
      r.update_us_max = std::max(r.update_us_max, us);
      if (m.seen)
      {
        if (!r.errors.empty())
          r.max_increase = std::max(r.max_increase, c->error_norm - r.errors.back());
        r.errors.push_back(c->error_norm);
      }
      ++r.updates;
    }
    else
    {
      c = &ctl.hold(t, q, t);
    }
    ++r.ticks;
    if (c->finished)
    {
      r.time = t;
      break;
    }
    for (int j = 0; j < q.size(); ++j)
      r.max_joint_speed_ratio = std::max(r.max_joint_speed_ratio, std::abs(c->qdot(j)) / ctl.jointSpeedLimits()(j));
    const Eigen::Vector3d p0 = w.arm.forward(q).translation();
    q += c->qdot * dt;  // the plant: exact for a velocity held over the tick
    r.max_linear_speed = std::max(r.max_linear_speed, (w.arm.forward(q).translation() - p0).norm() / dt);
    r.time = t;
  }
  r.code = ctl.code();
  r.final_error = (w.hand_c(q) - g_c).norm();
  r.final_rotation = thetaU(opt.R_c_hd * w.handRot_c(q).transpose()).norm();
  r.update_us_mean = r.updates ? sum_us / r.updates : 0.0;
  r.q = q;
  return r;
}

// Pregrasp-like starts: around a configuration with the hand ~0.55 m in front of the robot,
// approach axis forward; the goal ~8 cm from the hand, mostly along the approach.
struct Start
{
  Eigen::VectorXd q;
  Eigen::Vector3d g_c;
};

std::vector<Start> pregraspStarts(const World& w, int n, unsigned seed)
{
  Eigen::VectorXd q_nom(6);
  q_nom << 2.59036, 4.98437, 1.51226, 5.39181, 1.52003, 0.146377;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  std::vector<Start> out;
  while (static_cast<int>(out.size()) < n)
  {
    Eigen::VectorXd q = q_nom;
    for (int i = 0; i < 6; ++i)
      q(i) += 0.15 * U(rng);
    const Eigen::Isometry3d T_0_h = w.arm.forward(q);
    const Eigen::Vector3d approach_0 = T_0_h.linear().col(2);
    Eigen::Vector3d d0 = approach_0 + 0.6 * Eigen::Vector3d(U(rng), U(rng), U(rng));
    d0.normalize();
    const double dist = 0.08 + 0.01 * U(rng);
    const Eigen::Vector3d g_c = w.T_c_0 * (T_0_h.translation() + dist * d0);
    out.push_back({q, g_c});
  }
  return out;
}

// Open-loop baseline: resolve the believed target g^0 = T_c^0(believed) g^c by iterating the
// inverse differential kinematics on the arm model (an IK), as a look-then-move system would.
Eigen::VectorXd openLoopIK(const ArmKinematics& arm, Eigen::VectorXd q, const Eigen::Vector3d& g_0)
{
  DampedPseudoInverse pinv(0.0, 0.0);
  const Eigen::Matrix3d R_hold = arm.forward(q).linear();
  for (int it = 0; it < 200; ++it)
  {
    const Eigen::Isometry3d T = arm.forward(q);
    Eigen::VectorXd u(6);
    u << g_0 - T.translation(), orientationHoldLaw(T.linear(), R_hold, 1.0);
    if (u.norm() < 1e-12)
      break;
    pinv.compute(arm.jacobian(q));
    q += pinv.solve(u);
  }
  return q;
}

ServoParams loopParams()
{
  ServoParams p;
  p.stopping_distance = 0.001;  // run to 1 mm to measure convergence
  p.servo_timeout = 10.0;
  return p;
}

struct Stats
{
  std::vector<double> v;
  double mean() const
  {
    double s = 0;
    for (double x : v)
      s += x;
    return v.empty() ? 0 : s / v.size();
  }
  double max() const { return v.empty() ? 0 : *std::max_element(v.begin(), v.end()); }
};
}  // namespace

// 20 pregrasp-like starts, correct model, no latency: all reach < 1 mm, monotonically.
TEST(ServoLoop, ConvergesFrom20PregraspStarts)
{
  World w;
  const std::string believed = w.urdf_true;
  ServoController ctl = ServoController::fromUrdf(believed, loopParams());
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(believed);
  Stats time, err, upd, us, ratio, speed;
  double us_max = 0.0;
  for (const Start& s : pregraspStarts(w, 20, 1))
  {
    const SimResult r = simulate(w, ctl, s.q, s.g_c, T_0_c, SimOptions());
    EXPECT_EQ(StatusCode::SUCCESS, r.code) << ctl.message();
    EXPECT_LT(r.final_error, 1e-3);
    EXPECT_LT(r.max_increase, 1e-4) << "the error should decrease monotonically (no overshoot)";
    EXPECT_LE(r.max_joint_speed_ratio, 1.0 + 1e-9);
    EXPECT_LE(r.max_linear_speed, ctl.params().max_linear_speed * 1.02);
    time.v.push_back(r.time);
    err.v.push_back(r.final_error);
    upd.v.push_back(r.updates);
    us.v.push_back(r.update_us_mean);
    us_max = std::max(us_max, r.update_us_max);
    ratio.v.push_back(r.max_joint_speed_ratio);
    speed.v.push_back(r.max_linear_speed);
  }
  std::cout << "[ metric ] 20 starts, k=" << ctl.params().gain << ": time to 1 mm mean " << time.mean()
            << " s, max " << time.max() << " s; final error mean " << err.mean() * 1e3 << " mm, max "
            << err.max() * 1e3 << " mm; updates (15 Hz) mean " << upd.mean() << ", max " << upd.max()
            << "; update() mean " << us.mean() << " us, max " << us_max
            << " us; peak hand speed " << speed.max() << " m/s; peak joint speed ratio " << ratio.max()
            << std::endl;
  RecordProperty("convergence_time_mean_s", std::to_string(time.mean()));
  RecordProperty("final_error_max_m", std::to_string(err.max()));
  RecordProperty("update_us_mean", std::to_string(us.mean()));
}

// Same with a 50 ms capture-to-delivery latency (tag detection): still no overshoot at the default
// gain, while the reference's k = 12 overshoots.
TEST(ServoLoop, DefaultGainDoesNotOvershootWithLatency)
{
  World w;
  SimOptions opt;
  opt.latency = 0.05;
  ServoController ctl = ServoController::fromUrdf(w.urdf_true, loopParams());
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(w.urdf_true);
  Stats time, inc;
  for (const Start& s : pregraspStarts(w, 20, 2))
  {
    const SimResult r = simulate(w, ctl, s.q, s.g_c, T_0_c, opt);
    EXPECT_EQ(StatusCode::SUCCESS, r.code) << ctl.message();
    EXPECT_LT(r.final_error, 1e-3);
    EXPECT_LT(r.max_increase, 1e-4);
    time.v.push_back(r.time);
    inc.v.push_back(r.max_increase);
  }
  ServoParams p12 = loopParams();
  p12.gain = 12.0;
  ServoController ctl12 = ServoController::fromUrdf(w.urdf_true, p12);
  Stats time12, inc12;
  for (const Start& s : pregraspStarts(w, 20, 2))
  {
    const SimResult r = simulate(w, ctl12, s.q, s.g_c, T_0_c, opt);
    time12.v.push_back(r.time);
    inc12.v.push_back(r.max_increase);
  }
  std::cout << "[ metric ] 50 ms latency: k=3 time to 1 mm mean " << time.mean() << " s, worst error rise "
            << inc.max() * 1e3 << " mm; k=12 time mean " << time12.mean() << " s, worst error rise "
            << inc12.max() * 1e3 << " mm" << std::endl;
  EXPECT_GT(inc12.max(), 2e-4) << "k = 12 was expected to overshoot with 50 ms latency at 15 Hz";
}

// The believed arm mount is off by 8 cm (and, in a second model, also rotated by ~0.12 rad): the
// closed loop still converges to < 1 mm because h and g are both measured by the camera, while
// the open-loop target computed through the believed model misses by about 8 cm.
TEST(ServoLoop, ConvergesWithArmMountErrorWhereOpenLoopMisses)
{
  World w;
  struct Case
  {
    const char* model;
    double miss_min, miss_max;
  };
  const Case cases[] = {{"mbot_kinova_mount_8cm", 0.075, 0.085}, {"mbot_kinova_mount_8cm_rot", 0.06, 0.25}};
  for (const Case& cs : cases)
  {
    const std::string believed = loadModel(cs.model);
    const Eigen::Isometry3d T_0_c_believed = cameraInArmRoot(believed);
    const Eigen::Isometry3d T_0_c_true = w.T_c_0.inverse();
    ServoController ctl = ServoController::fromUrdf(believed, loopParams());
    Stats closed, open, time;
    for (const Start& s : pregraspStarts(w, 20, 3))
    {
      const SimResult r = simulate(w, ctl, s.q, s.g_c, T_0_c_believed, SimOptions());
      EXPECT_EQ(StatusCode::SUCCESS, r.code) << cs.model << ": " << ctl.message();
      EXPECT_LT(r.final_error, 1e-3) << cs.model;
      closed.v.push_back(r.final_error);
      time.v.push_back(r.time);

      // Open loop: move to where the believed model says the target is (the believed arm chain is
      // the same as the true one; only the mount differs), then look where the hand really is.
      const Eigen::VectorXd q_ol = openLoopIK(ctl.kinematics(), s.q, T_0_c_believed * s.g_c);
      const double model_miss = (ctl.kinematics().forward(q_ol).translation() - T_0_c_believed * s.g_c).norm();
      EXPECT_LT(model_miss, 1e-6) << "IK did not converge";
      const double miss = (w.hand_c(q_ol) - s.g_c).norm();
      EXPECT_GT(miss, cs.miss_min) << cs.model;
      EXPECT_LT(miss, cs.miss_max) << cs.model;
      open.v.push_back(miss);
    }
    const double rot_err = Eigen::AngleAxisd(T_0_c_believed.linear() * T_0_c_true.linear().transpose()).angle();
    std::cout << "[ metric ] " << cs.model << " (T_c^0 off by "
              << (T_0_c_believed.translation() - T_0_c_true.translation()).norm() * 1e3 << " mm, "
              << rot_err << " rad): closed loop final error max " << closed.max() * 1e3 << " mm in "
              << time.mean() << " s mean; open loop miss mean " << open.mean() * 1e3 << " mm, max "
              << open.max() * 1e3 << " mm" << std::endl;
  }
}

// Full 6-DoF PBVS: translation plus theta-u rotation towards a desired orientation 0.3 rad away.
TEST(ServoLoop, FullPoseConvergesInPositionAndOrientation)
{
  World w;
  ServoParams p = loopParams();
  p.stopping_angle = 0.005;
  ServoController ctl = ServoController::fromUrdf(w.urdf_true, p);
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(w.urdf_true);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  Stats time, rot;
  for (const Start& s : pregraspStarts(w, 10, 4))
  {
    SimOptions opt;
    opt.use_rotation = true;
    const Eigen::Vector3d axis = Eigen::Vector3d(U(rng), U(rng), U(rng)).normalized();
    opt.R_c_hd = Eigen::AngleAxisd(0.3, axis).toRotationMatrix() * w.handRot_c(s.q);
    const SimResult r = simulate(w, ctl, s.q, s.g_c, T_0_c, opt);
    EXPECT_EQ(StatusCode::SUCCESS, r.code) << ctl.message();
    EXPECT_LT(r.final_error, 1e-3);
    EXPECT_LT(r.final_rotation, 0.005);
    time.v.push_back(r.time);
    rot.v.push_back(r.final_rotation);
  }
  std::cout << "[ metric ] full pose, 0.3 rad + 8 cm: time mean " << time.mean() << " s, final rotation max "
            << rot.max() << " rad" << std::endl;
}

// Marker dropout mid-run: the command drops to zero at once (the arm stands still), the run
// resumes when the markers return and still converges.
TEST(ServoLoop, MarkerDropoutStopsThenResumes)
{
  World w;
  ServoController ctl = ServoController::fromUrdf(w.urdf_true, loopParams());
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(w.urdf_true);
  const Start s = pregraspStarts(w, 1, 6).front();

  // First run only up to the dropout, to know where the arm stands.
  SimOptions before;
  before.duration = 0.5;
  const SimResult r0 = simulate(w, ctl, s.q, s.g_c, T_0_c, before);
  ASSERT_EQ(StatusCode::RUNNING, r0.code);

  SimOptions opt;
  opt.dropout_from = 0.5;
  opt.dropout_to = 1.2;
  std::vector<std::string> warnings;
  ctl.setLogger([&](LogLevel l, const std::string& m) {
    if (l == LogLevel::WARN)
      warnings.push_back(m);
  });
  // Run to 1.0 s: the arm must not have moved after the dropout was seen (one frame + delivery).
  opt.duration = 1.0;
  const SimResult r1 = simulate(w, ctl, s.q, s.g_c, T_0_c, opt);
  EXPECT_EQ(StatusCode::MARKER_LOST, r1.code);
  EXPECT_FALSE(ctl.command().finished);
  EXPECT_TRUE(ctl.command().qdot.isZero());
  // The hand moved at most for one more frame period after 0.5 s.
  EXPECT_LT((w.hand_c(r1.q) - w.hand_c(r0.q)).norm(), ctl.params().max_linear_speed * (1.0 / 15 + 0.011));
  ASSERT_FALSE(warnings.empty());
  EXPECT_NE(std::string::npos, warnings.front().find("MARKER_LOST")) << warnings.front();

  opt.duration = 10.0;
  const SimResult r2 = simulate(w, ctl, s.q, s.g_c, T_0_c, opt);
  EXPECT_EQ(StatusCode::SUCCESS, r2.code) << ctl.message();
  EXPECT_LT(r2.final_error, 1e-3);
}

// A goal far out of reach: the arm stretches into the straight-arm singularity / a joint bound,
// the error stops decreasing and the run ends with KINEMATIC_LIMIT long before the timeout.
TEST(ServoLoop, UnreachableGoalEndsInKinematicLimit)
{
  World w;
  ServoParams p = loopParams();
  p.servo_timeout = 30.0;
  ServoController ctl = ServoController::fromUrdf(w.urdf_true, p);
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(w.urdf_true);
  const Start s = pregraspStarts(w, 1, 7).front();
  // 1.2 m further along the camera's optical axis: beyond the arm's reach.
  const Eigen::Vector3d g_far = s.g_c + Eigen::Vector3d(0.0, 0.0, 1.2);
  SimOptions opt;
  opt.duration = 30.0;
  const SimResult r = simulate(w, ctl, s.q, g_far, T_0_c, opt);
  EXPECT_EQ(StatusCode::KINEMATIC_LIMIT, r.code) << ctl.message();
  EXPECT_LT(r.time, 25.0);
  EXPECT_TRUE(ctl.command().qdot.isZero());
  for (int i = 0; i < 6; ++i)
  {
    const JointInfo& j = ctl.kinematics().joints()[i];
    EXPECT_GE(r.q(i), j.lower - 1e-9) << j.name;
    EXPECT_LE(r.q(i), j.upper + 1e-9) << j.name;
  }
  std::cout << "[ metric ] unreachable goal: " << toString(r.code) << " after " << r.time << " s: "
            << ctl.message() << std::endl;
}

// Time of one control step (Jacobian + SVD + law + limits) in this build, both modes.
TEST(ServoLoop, ControlStepTime)
{
  World w;
  ServoController ctl = ServoController::fromUrdf(w.urdf_true, loopParams());
  const Eigen::Isometry3d T_0_c = cameraInArmRoot(w.urdf_true);
  const Start s = pregraspStarts(w, 1, 8).front();
  for (bool rotation : {false, true})
  {
    ServoGoal goal = ServoGoal::fromParams(ctl.params());
    goal.timeout = 1e9;
    goal.use_rotation = rotation;
    ASSERT_EQ(StatusCode::RUNNING, ctl.start(0.0, goal));
    ServoInput in;
    in.q = s.q;
    in.hand_c = w.hand_c(s.q);
    in.hand_orientation_c = Eigen::Quaterniond(w.handRot_c(s.q));
    in.target_c = s.g_c;
    in.target_orientation_c =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()).toRotationMatrix() * w.handRot_c(s.q));
    in.T_0_c = T_0_c;
    const int N = 20000;
    double sink = 0.0;
    // CPU time of this process, not the wall clock: other jobs on a loaded machine do not count.
    const std::clock_t t0 = std::clock();
    for (int i = 0; i < N; ++i)
    {
      in.now = in.joint_stamp = in.hand_stamp = in.target_stamp = i * 1e-3;
      in.q(5) = s.q(5) + 1e-6 * (i % 7);
      sink += ctl.update(in).qdot(0);
    }
    const double us = 1e6 * double(std::clock() - t0) / CLOCKS_PER_SEC / N;
    EXPECT_TRUE(std::isfinite(sink));
    EXPECT_EQ(StatusCode::RUNNING, ctl.code()) << ctl.message();
    const char* mode = rotation ? "full_pose" : "translation";
    std::cout << "[ metric ] control step (Jacobian + SVD + law + limits, " << mode << " mode): " << us
              << " us mean over " << N << " steps" << std::endl;
    RecordProperty(std::string("control_step_us_") + mode, std::to_string(us));
#ifdef NDEBUG
    EXPECT_LT(us, 200.0) << "a control step should take tens of microseconds in a Release build";
#endif
  }
}
