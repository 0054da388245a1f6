// bench_servo_core: benchmark of the ROS-free servo core; prints one JSON object (flat keys,
// units in the names). `rosrun vs_grasping bench_servo` runs it next to a numpy implementation of
// the same step and merges the results; it can also be run alone:
//
//   bench_servo_core --urdf TRUE.urdf [--believed NAME=MODEL.urdf ...] [--steps 20000] [--starts 20]
//                    [--latency 0.05] [--seed 1]
//
// 1. Control step: ServoController::update() (forward kinematics for the orientation hold, KDL
//    Jacobian, damped SVD pseudo-inverse, PBVS law, speed and joint limits, termination) timed one
//    call at a time at a pregrasp configuration with fresh inputs: median and p95, us. Also
//    hold() (the 100 Hz tick between measurements) and the full-pose mode.
// 2. Closed loop on a kinematic plant (the true arm integrates qdot at 100 Hz, the camera measures
//    h and g at 15 Hz and delivers them after --latency s) from --starts pregrasp-like starts with
//    the goal ~8 cm away: time to the shipped stopping distance (0.01 m) and to 1 mm, the true
//    final error; the same with each believed model of --believed (e.g. the arm mount off by 8 cm;
//    keys end in _NAME), plus the miss of an open-loop (look-then-move) motion through it.
//    Only the rotation of T_c^0 enters the law, so a purely translational mount error gives the
//    same closed loop as the correct model; a rotated one tilts the approach path.
// 3. Stale input: the hand stops being seen; delay from the instant its last measurement becomes
//    older than measurement_timeout to the first zero command (should be <= one 10 ms tick).
//
// "check_*" keys describe the first timed step (inputs and the resulting qdot) so that another
// implementation can verify it computes the same thing.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "vs_grasping/servo_controller.h"
#include "vs_grasping/servo_law.h"

using namespace vs_grasping::servo;

namespace
{
std::string readFile(const std::string& path)
{
  std::ifstream f(path);
  if (!f)
    throw std::runtime_error("cannot read " + path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

Eigen::Isometry3d cameraInArmRoot(const std::string& urdf)
{
  const Eigen::Isometry3d T_b_0 = framePose(urdf, "base_link", "j2s6s300_link_base");
  const Eigen::Isometry3d T_b_c = framePose(urdf, "base_link", "camera_rgb_optical_frame", {{"head_pan_joint", 0.0}});
  return T_b_0.inverse() * T_b_c;
}

struct World
{
  ArmKinematics arm;
  Eigen::Isometry3d T_c_0;  // true arm root in the camera frame
  explicit World(const std::string& urdf) : arm(urdf), T_c_0(cameraInArmRoot(urdf).inverse()) {}
  Eigen::Vector3d hand_c(const Eigen::VectorXd& q) const { return T_c_0 * arm.forward(q).translation(); }
};

struct Start
{
  Eigen::VectorXd q;
  Eigen::Vector3d g_c;
};

// Pregrasp-like starts (as test/servo/test_servo_loop.cpp): hand ~0.55 m in front of the robot,
// goal 8 +- 1 cm away, mostly along the approach axis.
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
    Eigen::Vector3d d0 = T_0_h.linear().col(2) + 0.6 * Eigen::Vector3d(U(rng), U(rng), U(rng));
    d0.normalize();
    const double dist = 0.08 + 0.01 * U(rng);
    out.push_back({q, w.T_c_0 * (T_0_h.translation() + dist * d0)});
  }
  return out;
}

struct RunResult
{
  StatusCode code = StatusCode::IDLE;
  double time = 0.0;         // s until the result (or the end)
  double final_error = 0.0;  // true |h - g|, m
  double zero_delay = -1.0;  // s from "last measurement stale" to the first zero command (dropout runs)
};

// The closed loop: 100 Hz plant, 15 Hz camera with `latency`; the hand is not seen from
// `dropout_from` on (s, < 0: never).
RunResult simulate(const World& w, ServoController& ctl, Eigen::VectorXd q, const Eigen::Vector3d& g_c,
                   const Eigen::Isometry3d& T_0_c_believed, double latency, double duration,
                   double dropout_from = -1.0)
{
  const double dt = 0.01, frame = 1.0 / 15.0;
  RunResult r;
  if (ctl.start(0.0) != StatusCode::RUNNING)
    throw std::runtime_error("start failed: " + ctl.message());
  struct Meas
  {
    double deliver;
    Eigen::Vector3d h;
  };
  std::deque<Meas> pending;
  int next_frame = 0;
  double last_delivered = -1.0;
  const int n = static_cast<int>(std::lround(duration / dt));
  for (int i = 0; i <= n; ++i)
  {
    const double t = i * dt;
    if (t + 1e-9 >= next_frame * frame)
    {
      if (dropout_from < 0.0 || t < dropout_from)
        pending.push_back({t + latency, w.hand_c(q)});
      ++next_frame;
    }
    const ServoCommand* c;
    if (!pending.empty() && pending.front().deliver <= t + 1e-9)
    {
      ServoInput in;
      in.now = in.joint_stamp = t;
      in.q = q;
      in.hand_c = pending.front().h;
      in.hand_stamp = t;  // arrival time, as servo_node passes it
      in.target_c = g_c;
      in.target_stamp = t;
      in.T_0_c = T_0_c_believed;
      pending.pop_front();
      c = &ctl.update(in);
      last_delivered = t;
    }
    else
    {
      c = &ctl.hold(t, q, t);
    }
    if (dropout_from >= 0.0 && r.zero_delay < 0.0 && t >= dropout_from && c->qdot.isZero() && last_delivered >= 0)
    {
      r.zero_delay = t - (last_delivered + ctl.params().measurement_timeout);
      r.time = t;
      break;
    }
    r.time = t;
    if (c->finished)
      break;
    q += c->qdot * dt;
  }
  r.code = ctl.code();
  r.final_error = (w.hand_c(q) - g_c).norm();
  return r;
}

// Look-then-move baseline: IK to the target as the believed model places it.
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

double quantile(std::vector<double> v, double p)
{
  if (v.empty())
    return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = p * (v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}
double mean(const std::vector<double>& v)
{
  double s = 0;
  for (double x : v)
    s += x;
  return v.empty() ? std::nan("") : s / v.size();
}
double maxOf(const std::vector<double>& v) { return v.empty() ? std::nan("") : *std::max_element(v.begin(), v.end()); }

class Json
{
public:
  void add(const std::string& k, double v)
  {
    std::ostringstream os;
    os.precision(6);
    if (std::isfinite(v))
      os << v;
    else
      os << "null";
    item(k, os.str());
  }
  void add(const std::string& k, int v) { item(k, std::to_string(v)); }
  void add(const std::string& k, const std::string& v) { item(k, "\"" + v + "\""); }
  /// Entries in storage (column-major) order.
  void addVec(const std::string& k, const Eigen::MatrixXd& v)
  {
    std::ostringstream os;
    os.precision(17);
    os << "[";
    for (Eigen::Index i = 0; i < v.size(); ++i)
      os << (i ? ", " : "") << v.data()[i];
    os << "]";
    item(k, os.str());
  }
  std::string str() const { return "{" + body_ + "\n}"; }

private:
  void item(const std::string& k, const std::string& v) { body_ += (body_.empty() ? "\n  \"" : ",\n  \"") + k + "\": " + v; }
  std::string body_;
};

struct Args
{
  std::string urdf;
  std::vector<std::pair<std::string, std::string>> believed;  // name, path
  int steps = 20000, starts = 20;
  double latency = 0.05;
  unsigned seed = 1;
};

Args parse(int argc, char** argv)
{
  Args a;
  for (int i = 1; i < argc; ++i)
  {
    const std::string k = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc)
        throw std::invalid_argument(k + " needs a value");
      return argv[++i];
    };
    if (k == "--urdf")
      a.urdf = val();
    else if (k == "--believed")
    {
      const std::string v = val();
      const size_t eq = v.find('=');
      if (eq == std::string::npos || eq == 0)
        throw std::invalid_argument("--believed takes NAME=MODEL.urdf, got " + v);
      a.believed.emplace_back(v.substr(0, eq), v.substr(eq + 1));
    }
    else if (k == "--steps")
      a.steps = std::stoi(val());
    else if (k == "--starts")
      a.starts = std::stoi(val());
    else if (k == "--latency")
      a.latency = std::stod(val());
    else if (k == "--seed")
      a.seed = static_cast<unsigned>(std::stoul(val()));
    else
      throw std::invalid_argument("unknown argument " + k +
                                  " (usage: bench_servo_core --urdf TRUE.urdf [--believed NAME=MODEL.urdf ...] [--steps N] "
                                  "[--starts N] [--latency S] [--seed N])");
  }
  if (a.urdf.empty())
    throw std::invalid_argument("--urdf TRUE.urdf is required (the robot model, e.g. from xacro)");
  if (a.steps < 100 || a.starts < 1 || !(a.latency >= 0.0))
    throw std::invalid_argument("--steps must be >= 100, --starts >= 1, --latency >= 0 s");
  return a;
}

// Times update() (or hold()) call by call at start s; returns per-call microseconds.
std::vector<double> timeSteps(ServoController& ctl, const World& w, const Start& s, const Eigen::Isometry3d& T_0_c,
                              int steps, bool rotation, bool hold, Json* check)
{
  ServoGoal goal = ServoGoal::fromParams(ctl.params());
  goal.timeout = 1e9;
  goal.use_rotation = rotation;
  if (ctl.start(0.0, goal) != StatusCode::RUNNING)
    throw std::runtime_error("start failed: " + ctl.message());
  ServoInput in;
  in.q = s.q;
  in.hand_c = w.hand_c(s.q);
  const Eigen::Matrix3d R_c_h = w.T_c_0.linear() * w.arm.forward(s.q).linear();
  in.hand_orientation_c = Eigen::Quaterniond(R_c_h);
  in.target_c = s.g_c;
  in.target_orientation_c = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()).toRotationMatrix() * R_c_h);
  in.T_0_c = T_0_c;
  std::vector<double> us;
  us.reserve(steps);
  double sink = 0.0;
  for (int i = 0; i < steps; ++i)
  {
    const double t = i * 1e-3;
    in.now = in.joint_stamp = in.hand_stamp = in.target_stamp = t;
    in.q(5) = s.q(5) + 1e-6 * (i % 7);
    if (hold && i > 0)
    {
      const auto t0 = std::chrono::steady_clock::now();
      sink += ctl.hold(t, in.q, t).qdot(0);
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
      if (i % 5 == 0)
        ctl.update(in);  // keep the measurements fresh
      continue;
    }
    const auto t0 = std::chrono::steady_clock::now();
    const ServoCommand& c = ctl.update(in);
    const double dt = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    sink += c.qdot(0);
    if (i > 0)
      us.push_back(dt);
    if (i == 0 && check)
    {
      check->addVec("check_q_rad", in.q);
      check->addVec("check_hand_c_m", in.hand_c);
      check->addVec("check_target_c_m", in.target_c);
      const Eigen::Matrix4d T = T_0_c.matrix().transpose();  // row-major flattening
      check->addVec("check_T_0_c_rowmajor", T);
      check->addVec("check_qdot_rad_s", c.qdot);
    }
  }
  if (!std::isfinite(sink) || ctl.code() != StatusCode::RUNNING)
    throw std::runtime_error("timed steps did not run: " + ctl.message());
  return us;
}
}  // namespace

int main(int argc, char** argv)
{
  try
  {
    const Args a = parse(argc, argv);
    const std::string urdf_true = readFile(a.urdf);
    const World w(urdf_true);
    const ServoParams shipped;  // the defaults config/servo.yaml ships
    Json j;
    j.add("gain_1_per_s", shipped.gain);
    j.add("stopping_distance_m", shipped.stopping_distance);
    j.add("max_linear_speed_m_s", shipped.max_linear_speed);

    // 1. control step time
    {
      ServoController ctl = ServoController::fromUrdf(urdf_true, shipped);
      const Eigen::Isometry3d T_0_c = cameraInArmRoot(urdf_true);
      const Start s = pregraspStarts(w, 1, 8).front();
      const std::vector<double> tr = timeSteps(ctl, w, s, T_0_c, a.steps, false, false, &j);
      const std::vector<double> fp = timeSteps(ctl, w, s, T_0_c, a.steps, true, false, nullptr);
      const std::vector<double> ho = timeSteps(ctl, w, s, T_0_c, a.steps, false, true, nullptr);
      j.add("control_step_steps", a.steps);
      j.add("control_step_us_median", quantile(tr, 0.5));
      j.add("control_step_us_p95", quantile(tr, 0.95));
      j.add("control_step_full_pose_us_median", quantile(fp, 0.5));
      j.add("control_step_full_pose_us_p95", quantile(fp, 0.95));
      j.add("hold_tick_us_median", quantile(ho, 0.5));
      j.add("hold_tick_us_p95", quantile(ho, 0.95));
    }

    // 2. closed loop on the kinematic plant
    j.add("loop_starts", a.starts);
    j.add("loop_latency_s", a.latency);
    struct Model
    {
      std::string key, urdf;
    };
    std::vector<Model> models{{"correct_model", urdf_true}};
    for (const auto& b : a.believed)
      models.push_back({b.first, readFile(b.second)});
    const std::vector<Start> starts = pregraspStarts(w, a.starts, a.seed);
    for (const Model& m : models)
    {
      const Eigen::Isometry3d T_0_c_b = cameraInArmRoot(m.urdf);
      for (double sd : {shipped.stopping_distance, 0.001})
      {
        ServoParams p = shipped;
        p.stopping_distance = sd;
        p.servo_timeout = 20.0;
        ServoController ctl = ServoController::fromUrdf(m.urdf, p);
        std::vector<double> time, err;
        int ok = 0;
        for (const Start& s : starts)
        {
          const RunResult r = simulate(w, ctl, s.q, s.g_c, T_0_c_b, a.latency, 20.0);
          ok += r.code == StatusCode::SUCCESS;
          time.push_back(r.time);
          err.push_back(r.final_error);
        }
        const std::string sfx = (sd == shipped.stopping_distance ? std::string() : std::string("_1mm")) + "_" + m.key;
        j.add("loop_success" + sfx, ok);
        j.add("loop_time_s_mean" + sfx, mean(time));
        j.add("loop_time_s_max" + sfx, maxOf(time));
        j.add("loop_final_error_m_mean" + sfx, mean(err));
        j.add("loop_final_error_m_max" + sfx, maxOf(err));
      }
      if (m.key != "correct_model")
      {
        const Eigen::Isometry3d T_0_c_true = w.T_c_0.inverse();
        j.add("T_c0_offset_m_" + m.key, (T_0_c_b.translation() - T_0_c_true.translation()).norm());
        j.add("T_c0_rotation_rad_" + m.key,
              Eigen::AngleAxisd(T_0_c_b.linear() * T_0_c_true.linear().transpose()).angle());
        ServoController ctl = ServoController::fromUrdf(m.urdf, shipped);
        std::vector<double> miss;
        for (const Start& s : starts)
        {
          const Eigen::VectorXd q_ol = openLoopIK(ctl.kinematics(), s.q, T_0_c_b * s.g_c);
          miss.push_back((w.hand_c(q_ol) - s.g_c).norm());
        }
        j.add("open_loop_miss_m_mean_" + m.key, mean(miss));
        j.add("open_loop_miss_m_max_" + m.key, maxOf(miss));
      }
    }

    // 3. stale input -> zero command
    {
      ServoParams p = shipped;
      p.servo_timeout = 20.0;
      ServoController ctl = ServoController::fromUrdf(urdf_true, p);
      const Eigen::Isometry3d T_0_c = cameraInArmRoot(urdf_true);
      std::vector<double> delay;
      for (const Start& s : starts)
        delay.push_back(simulate(w, ctl, s.q, s.g_c, T_0_c, a.latency, 5.0, 0.4).zero_delay);
      j.add("measurement_timeout_s", p.measurement_timeout);
      j.add("stale_to_zero_command_s_max", maxOf(delay));
    }
    std::cout << j.str() << std::endl;
    return 0;
  }
  catch (const std::exception& e)
  {
    std::cerr << "bench_servo_core: " << e.what() << std::endl;
    return 2;
  }
}
