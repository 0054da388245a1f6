// Unit tests of the ROS-free servo core: status codes, parameter validation, KDL chain and
// Jacobian (against finite differences of forward kinematics), SVD pseudo-inverse and damped
// least squares, the PBVS law, joint speed and position limits, the termination monitor, and
// the controller's reaction to stale or invalid input. No ROS master, no simulator.
//
// The URDFs are generated from urdf/mbot_kinova.urdf.xacro at build time (cmake/servo_core.cmake)
// into VS_GRASPING_TEST_URDF_DIR.
#include <cmath>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "vs_grasping/arm_kinematics.h"
#include "vs_grasping/damped_pseudo_inverse.h"
#include "vs_grasping/servo_controller.h"
#include "vs_grasping/servo_law.h"
#include "vs_grasping/servo_monitor.h"
#include "vs_grasping/servo_params.h"
#include "vs_grasping/servo_status.h"

using namespace vs_grasping::servo;

namespace
{
constexpr double kDeg = M_PI / 180.0;

std::string loadUrdf(const std::string& name)
{
  const std::string path = std::string(VS_GRASPING_TEST_URDF_DIR) + "/" + name + ".urdf";
  std::ifstream f(path);
  if (!f)
    throw std::runtime_error("test URDF missing: " + path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

const std::string& trueUrdf()
{
  static const std::string u = loadUrdf("mbot_kinova_true");
  return u;
}

// A pregrasp-like configuration: hand ~0.55 m in front of the robot above the table, approach
// (hand_tool z) pointing forward, well away from joint limits and singularities.
Eigen::VectorXd pregraspQ()
{
  Eigen::VectorXd q(6);
  q << 2.59036, 4.98437, 1.51226, 5.39181, 1.52003, 0.146377;
  return q;
}

Eigen::VectorXd randomQ(std::mt19937& rng, const ArmKinematics& kin, double keep_off = 0.2)
{
  Eigen::VectorXd q(kin.numJoints());
  for (int i = 0; i < kin.numJoints(); ++i)
  {
    const JointInfo& j = kin.joints()[i];
    const double lo = j.continuous ? -M_PI : j.lower + keep_off;
    const double hi = j.continuous ? M_PI : j.upper - keep_off;
    q(i) = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

Eigen::Vector3d logRotation(const Eigen::Matrix3d& R)
{
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}
}  // namespace

// ------------------------------------------------------------------------------------------------
TEST(ServoStatus, ValuesAndNames)
{
  EXPECT_EQ(0, static_cast<int>(StatusCode::SUCCESS));
  EXPECT_STREQ("SUCCESS", toString(StatusCode::SUCCESS));
  EXPECT_STREQ("KINEMATIC_LIMIT", toString(StatusCode::KINEMATIC_LIMIT));
  EXPECT_STREQ("NO_TARGET", toString(StatusCode::NO_TARGET));
  const StatusCode failures[] = {StatusCode::UNKNOWN_CLASS, StatusCode::NOT_DETECTED,
                                 StatusCode::NO_PREGRASP,   StatusCode::PLANNING_FAILED,
                                 StatusCode::MARKER_LOST,   StatusCode::SERVO_TIMEOUT,
                                 StatusCode::KINEMATIC_LIMIT, StatusCode::GRASP_FAILED,
                                 StatusCode::BUSY,          StatusCode::PREEMPTED,
                                 StatusCode::NO_TARGET,     StatusCode::NO_JOINT_STATE,
                                 StatusCode::INVALID_GOAL};
  std::set<int> values;
  std::set<std::string> names;
  for (StatusCode c : failures)
  {
    EXPECT_LT(static_cast<int>(c), 0) << toString(c);
    EXPECT_TRUE(isResult(c));
    values.insert(static_cast<int>(c));
    names.insert(toString(c));
    EXPECT_STRNE("UNKNOWN_CODE", toString(c));
    EXPECT_STRNE("unknown status code", describe(c));
  }
  EXPECT_EQ(values.size(), sizeof(failures) / sizeof(failures[0]));
  EXPECT_EQ(names.size(), sizeof(failures) / sizeof(failures[0]));
  EXPECT_FALSE(isResult(StatusCode::RUNNING));
  EXPECT_FALSE(isResult(StatusCode::IDLE));
}

// ------------------------------------------------------------------------------------------------
TEST(ServoParams, DefaultsAreValid)
{
  ServoParams p;
  EXPECT_EQ("", p.validate());
  EXPECT_NO_THROW(p.validateOrThrow());
  EXPECT_EQ("", ServoGoal::fromParams(p).validate());
  EXPECT_DOUBLE_EQ(0.01, p.stopping_distance);
  EXPECT_DOUBLE_EQ(0.1, p.measurement_timeout);
}

TEST(ServoParams, BadFieldIsNamedWithUnit)
{
  ServoParams p;
  p.gain = -1.0;
  const std::string e = p.validate();
  EXPECT_NE(std::string::npos, e.find("'gain'")) << e;
  EXPECT_NE(std::string::npos, e.find("(1/s)")) << e;
  EXPECT_NE(std::string::npos, e.find("-1")) << e;
  EXPECT_THROW(p.validateOrThrow(), std::invalid_argument);

  ServoParams q;
  q.stopping_distance = 0.0;
  EXPECT_NE(std::string::npos, q.validate().find("'stopping_distance'"));
  EXPECT_NE(std::string::npos, q.validate().find("(m)"));

  ServoParams r;
  r.measurement_timeout = std::nan("");
  EXPECT_NE(std::string::npos, r.validate().find("'measurement_timeout'"));

  ServoParams s;
  s.joint_speed_fraction = 1.5;
  EXPECT_NE(std::string::npos, s.validate().find("'joint_speed_fraction'"));

  ServoParams t;
  t.max_joint_speeds = {0.5, 0.5, -0.5, 0.5, 0.5, 0.5};
  EXPECT_NE(std::string::npos, t.validate().find("'max_joint_speeds[2]'")) << t.validate();
  EXPECT_NE(std::string::npos, t.validate().find("(rad/s)"));

  ServoParams a;
  a.adaptive_gain = true;
  a.gain_at_zero = 1.0;
  a.gain_at_infinity = 2.0;
  EXPECT_NE(std::string::npos, a.validate().find("'gain_at_infinity'")) << a.validate();

  ServoGoal g;
  g.timeout = -3;
  EXPECT_NE(std::string::npos, g.validate().find("'timeout'"));
  EXPECT_NE(std::string::npos, g.validate().find("(s)"));
}

TEST(ServoParams, ControllerFailsFast)
{
  ServoParams p;
  p.max_linear_speed = 0.0;
  try
  {
    ServoController::fromUrdf(trueUrdf(), p);
    FAIL() << "expected std::invalid_argument";
  }
  catch (const std::invalid_argument& e)
  {
    EXPECT_NE(std::string::npos, std::string(e.what()).find("'max_linear_speed'")) << e.what();
    EXPECT_NE(std::string::npos, std::string(e.what()).find("(m/s)")) << e.what();
  }
  ServoParams q;
  q.max_joint_speeds = {0.5, 0.5};
  EXPECT_THROW(ServoController::fromUrdf(trueUrdf(), q), std::invalid_argument);
}

// ------------------------------------------------------------------------------------------------
TEST(ArmKinematics, ChainAndLimitsFromUrdf)
{
  ArmKinematics kin(trueUrdf());
  ASSERT_EQ(6, kin.numJoints());
  const auto& j = kin.joints();
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ("j2s6s300_joint_" + std::to_string(i + 1), j[i].name);
  EXPECT_TRUE(j[0].continuous);
  EXPECT_TRUE(j[3].continuous);
  EXPECT_TRUE(j[5].continuous);
  EXPECT_NEAR(47 * kDeg, j[1].lower, 1e-6);
  EXPECT_NEAR(313 * kDeg, j[1].upper, 1e-6);
  EXPECT_NEAR(19 * kDeg, j[2].lower, 1e-6);
  EXPECT_NEAR(341 * kDeg, j[2].upper, 1e-6);
  EXPECT_NEAR(30 * kDeg, j[4].lower, 1e-6);
  EXPECT_NEAR(330 * kDeg, j[4].upper, 1e-6);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(36 * kDeg, j[i].max_speed, 1e-6);
  for (int i = 3; i < 6; ++i)
    EXPECT_NEAR(48 * kDeg, j[i].max_speed, 1e-6);

  // The chain from base_link has the same joints; FK differs by the fixed arm mount.
  ArmKinematics from_base(trueUrdf(), "base_link", "hand_tool");
  ASSERT_EQ(6, from_base.numJoints());
  const Eigen::Isometry3d T_b_0 = framePose(trueUrdf(), "base_link", "j2s6s300_link_base");
  const Eigen::VectorXd q = pregraspQ();
  EXPECT_TRUE((T_b_0 * kin.forward(q)).isApprox(from_base.forward(q), 1e-12));
  // The mount of xacro's default: 0.06 -0.15 0.76 in base_link.
  EXPECT_TRUE(T_b_0.translation().isApprox(Eigen::Vector3d(0.06, -0.15, 0.76), 1e-12));
}

TEST(ArmKinematics, MissingLinkIsNamed)
{
  try
  {
    ArmKinematics kin(trueUrdf(), "j2s6s300_link_base", "no_such_link");
    FAIL() << "expected std::runtime_error";
  }
  catch (const std::runtime_error& e)
  {
    EXPECT_NE(std::string::npos, std::string(e.what()).find("no_such_link")) << e.what();
  }
  EXPECT_THROW(ArmKinematics("<robot name='x'><oops", "a", "b"), std::runtime_error);
}

// Analytic (KDL) Jacobian against central finite differences of KDL forward kinematics.
TEST(ArmKinematics, JacobianMatchesFiniteDifferences)
{
  ArmKinematics kin(trueUrdf());
  std::mt19937 rng(42);
  const double h = 1e-6;
  double worst = 0.0;
  for (int trial = 0; trial < 50; ++trial)
  {
    const Eigen::VectorXd q = randomQ(rng, kin, 0.0);
    const Jacobian6 J = kin.jacobian(q);
    for (int i = 0; i < kin.numJoints(); ++i)
    {
      Eigen::VectorXd qp = q, qm = q;
      qp(i) += h;
      qm(i) -= h;
      const Eigen::Isometry3d Tp = kin.forward(qp), Tm = kin.forward(qm);
      const Eigen::Vector3d v = (Tp.translation() - Tm.translation()) / (2 * h);
      const Eigen::Vector3d w = logRotation(Tp.linear() * Tm.linear().transpose()) / (2 * h);
      Eigen::Matrix<double, 6, 1> col;
      col << v, w;
      const double err = (col - J.col(i)).cwiseAbs().maxCoeff();
      worst = std::max(worst, err);
      EXPECT_LT(err, 1e-6) << "joint " << i << " at q = " << q.transpose() << "\nFD  " << col.transpose()
                           << "\nKDL " << J.col(i).transpose();
    }
  }
  RecordProperty("jacobian_fd_max_abs_error", std::to_string(worst));
  std::cout << "[ metric ] Jacobian vs finite differences, 50 random q: max |error| = " << worst
            << std::endl;
}

// ------------------------------------------------------------------------------------------------
TEST(DampedPseudoInverse, PenroseConditionsAndEigenReference)
{
  std::mt19937 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  DampedPseudoInverse pinv(0.0, 0.0);  // no damping: exact Moore-Penrose inverse
  // Shapes include wide, tall and rank-deficient matrices.
  const int shapes[][3] = {{6, 6, 6}, {3, 6, 3}, {6, 7, 6}, {7, 4, 4}, {6, 6, 4}, {5, 6, 3}};
  for (const auto& s : shapes)
  {
    const int m = s[0], n = s[1], r = s[2];
    const Eigen::MatrixXd A = Eigen::MatrixXd::NullaryExpr(m, r, [&]() { return n01(rng); });
    const Eigen::MatrixXd B = Eigen::MatrixXd::NullaryExpr(r, n, [&]() { return n01(rng); });
    const Eigen::MatrixXd J = A * B;  // rank r
    pinv.compute(J);
    const Eigen::MatrixXd P = pinv.matrix();
    ASSERT_EQ(n, P.rows());
    ASSERT_EQ(m, P.cols());
    const double tol = 1e-9 * (1.0 + J.norm());
    EXPECT_LT((J * P * J - J).norm(), tol) << m << "x" << n << " rank " << r;
    EXPECT_LT((P * J * P - P).norm(), tol * (1.0 + P.norm()));
    EXPECT_LT((J * P - (J * P).transpose()).norm(), tol);
    EXPECT_LT((P * J - (P * J).transpose()).norm(), tol);
    const Eigen::MatrixXd ref = J.completeOrthogonalDecomposition().pseudoInverse();
    EXPECT_LT((P - ref).norm(), 1e-8 * (1.0 + ref.norm())) << m << "x" << n << " rank " << r;
    // solve() is J# b without forming J#.
    const Eigen::VectorXd b = Eigen::VectorXd::NullaryExpr(m, [&]() { return n01(rng); });
    EXPECT_LT((pinv.solve(b) - P * b).norm(), 1e-10 * (1.0 + (P * b).norm()));
    // Manipulability sqrt(det(J J^T)).
    if (m <= n)
    {
      const double det = (J * J.transpose()).determinant();
      EXPECT_NEAR(std::sqrt(std::max(0.0, det)), pinv.manipulability(), 1e-8 * (1.0 + std::sqrt(std::abs(det))));
    }
    else
    {
      EXPECT_EQ(0.0, pinv.manipulability());
    }
  }
}

TEST(DampedPseudoInverse, ArmJacobianAwayFromSingularitiesIsExact)
{
  ArmKinematics kin(trueUrdf());
  DampedPseudoInverse pinv(0.05, 0.05);
  const Eigen::MatrixXd J = kin.jacobian(pregraspQ());
  pinv.compute(J);
  EXPECT_FALSE(pinv.damped());
  EXPECT_GT(pinv.minSingularValue(), 0.05);
  const Eigen::MatrixXd P = pinv.matrix();
  EXPECT_LT((J * P - Eigen::MatrixXd::Identity(6, 6)).norm(), 1e-9);
  EXPECT_NEAR(std::abs(J.determinant()), pinv.manipulability(), 1e-12);
}

TEST(DampedPseudoInverse, DampingIsContinuous)
{
  const double eps = 0.05, lmax = 0.04;
  EXPECT_DOUBLE_EQ(0.0, dampingForSingularValue(0.2, eps, lmax));
  EXPECT_DOUBLE_EQ(0.0, dampingForSingularValue(eps, eps, lmax));
  EXPECT_DOUBLE_EQ(lmax, dampingForSingularValue(0.0, eps, lmax));
  double prev = dampingForSingularValue(0.0, eps, lmax);
  for (double s = 0.0; s <= 0.06; s += 1e-4)
  {
    const double l = dampingForSingularValue(s, eps, lmax);
    EXPECT_LE(l, prev + 1e-15);  // non-increasing in s
    prev = l;
  }
  EXPECT_LT(dampingForSingularValue(eps - 1e-6, eps, lmax), 1e-3);  // no jump at the threshold
}

// Near and at the straight-arm singularity (elbow j3 = pi) the damped solution stays bounded and
// varies smoothly, while the exact pseudo-inverse blows up.
TEST(DampedPseudoInverse, BoundedAtAndNearStraightArm)
{
  ArmKinematics kin(trueUrdf());
  Eigen::VectorXd q = pregraspQ();
  q(2) = M_PI;  // elbow straight
  DampedPseudoInverse exact(0.0, 0.0);
  exact.compute(kin.jacobian(q));
  EXPECT_LT(exact.minSingularValue(), 1e-3) << "j3 = pi should be singular";

  const double eps = 0.05, lmax = 0.05;
  DampedPseudoInverse dls(eps, lmax);
  Eigen::Matrix<double, 6, 1> u;
  u << 0.1, 0.0, 0.0, 0.0, 0.0, 0.0;  // 0.1 m/s along frame-0 x
  // u in a direction the straight arm cannot produce (along the arm) is the worst case;
  // sweep a set of directions.
  double worst_dls = 0.0, worst_exact = 0.0, worst_jump = 0.0;
  for (int dir = 0; dir < 3; ++dir)
  {
    u.setZero();
    u(dir) = 0.1;
    Eigen::VectorXd prev;
    for (double d = -0.2; d <= 0.2 + 1e-12; d += 0.002)
    {
      Eigen::VectorXd qq = q;
      qq(2) = M_PI + d;
      const Eigen::MatrixXd J = kin.jacobian(qq);
      dls.compute(J);
      exact.compute(J);
      const Eigen::VectorXd qd = dls.solve(u);
      const Eigen::VectorXd qe = exact.solve(u);
      ASSERT_TRUE(qd.allFinite());
      worst_dls = std::max(worst_dls, qd.norm());
      worst_exact = std::max(worst_exact, qe.norm());
      if (prev.size())
        worst_jump = std::max(worst_jump, (qd - prev).norm());
      prev = qd;
    }
  }
  // Bounded: each singular direction's gain s/(s^2 + lambda^2) is at most 1/eps outside the
  // damped region and at most ~1/(2 lambda) inside it.
  EXPECT_LT(worst_dls, 0.1 / (2 * lmax) * 1.0001 + 0.1 / eps);
  EXPECT_GT(worst_exact, 20.0 * worst_dls) << "the undamped inverse should blow up here";
  // Smooth: 0.002 rad steps of the elbow change the command by a small amount.
  EXPECT_LT(worst_jump, 0.2);
  std::cout << "[ metric ] straight arm sweep: max |qdot| damped " << worst_dls << " rad/s, exact "
            << worst_exact << " rad/s, max step change " << worst_jump << " rad/s" << std::endl;
}

// ------------------------------------------------------------------------------------------------
TEST(ServoLaw, TranslationIsEquation52)
{
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d h(0.1, -0.02, 0.6), g(0.05, 0.03, 0.62);
  const Eigen::Vector3d v = translationLaw(R, h, g, 3.0);
  EXPECT_TRUE(v.isApprox(-3.0 * R * (h - g), 1e-12));
  EXPECT_TRUE(translationLaw(R, g, g, 3.0).isZero(1e-15));
}

TEST(ServoLaw, RotationTurnsTowardsDesired)
{
  const Eigen::Matrix3d R_0_c = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Matrix3d R_c_hd = Eigen::AngleAxisd(1.0, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  const Eigen::Matrix3d R_c_h =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 0, 1).normalized()).toRotationMatrix() * R_c_hd;
  const Eigen::Vector3d w0 = rotationLaw(R_0_c, R_c_h, R_c_hd, 2.0);
  // Apply w (frame 0) for a short time: in camera axes it is R_0_c^T w0.
  const Eigen::Vector3d wc = R_0_c.transpose() * w0;
  const double dt = 0.01;
  const Eigen::Matrix3d R_next = Eigen::AngleAxisd(wc.norm() * dt, wc.normalized()).toRotationMatrix() * R_c_h;
  const double before = thetaU(R_c_hd * R_c_h.transpose()).norm();
  const double after = thetaU(R_c_hd * R_next.transpose()).norm();
  EXPECT_NEAR(0.3, before, 1e-9);
  EXPECT_NEAR(before * (1.0 - 2.0 * dt), after, 1e-4);
  EXPECT_TRUE(rotationLaw(R_0_c, R_c_hd, R_c_hd, 2.0).isZero(1e-12));
  // Orientation hold: zero at the hold orientation, restoring otherwise.
  EXPECT_TRUE(orientationHoldLaw(R_c_hd, R_c_hd, 1.0).isZero(1e-12));
  const Eigen::Vector3d wh = orientationHoldLaw(R_c_h, R_c_hd, 1.0);
  EXPECT_TRUE(wh.isApprox(thetaU(R_c_hd * R_c_h.transpose()), 1e-12));
}

TEST(ServoLaw, CartesianSaturationKeepsDirection)
{
  Eigen::Vector3d v(0.3, -0.4, 0.0);
  EXPECT_NEAR(0.2, saturateNorm(v, 0.1), 1e-12);
  EXPECT_NEAR(0.1, v.norm(), 1e-12);
  EXPECT_TRUE(v.normalized().isApprox(Eigen::Vector3d(0.6, -0.8, 0.0), 1e-12));
  Eigen::Vector3d small(0.01, 0, 0);
  EXPECT_EQ(1.0, saturateNorm(small, 0.1));
  EXPECT_EQ(0.01, small.x());
}

TEST(ServoLaw, JointSpeedScalingKeepsDirection)
{
  Eigen::VectorXd max_speeds(6);
  max_speeds << 0.6, 0.6, 0.6, 0.8, 0.8, 0.8;
  Eigen::VectorXd qdot(6);
  qdot << 0.3, -1.2, 0.1, 2.0, -0.4, 0.0;
  const Eigen::VectorXd before = qdot;
  const double s = scaleToJointSpeedLimits(qdot, max_speeds);
  EXPECT_NEAR(0.4, s, 1e-12);  // joint 4 (2.0 rad/s vs 0.8) binds
  EXPECT_NEAR(1.0, qdot.normalized().dot(before.normalized()), 1e-12);  // same direction
  EXPECT_NEAR(1.0, (qdot.cwiseAbs().array() / max_speeds.array()).maxCoeff(), 1e-12);
  for (int i = 0; i < 6; ++i)
    EXPECT_LE(std::abs(qdot(i)), max_speeds(i) + 1e-12);
  // Clipping joint 4 alone would have changed the direction; scaling never does.
  Eigen::VectorXd ok(6);
  ok << 0.1, 0.1, 0.1, 0.1, 0.1, 0.1;
  EXPECT_EQ(1.0, scaleToJointSpeedLimits(ok, max_speeds));
}

TEST(ServoLaw, JointLimitMarginSlowsAndStops)
{
  ArmKinematics kin(trueUrdf());
  const auto& joints = kin.joints();
  const double m = 0.15;
  Eigen::VectorXd q = pregraspQ();
  Eigen::VectorXd qdot = Eigen::VectorXd::Constant(6, 0.1);

  auto r = jointLimitScale(q, qdot, joints, m);
  EXPECT_EQ(1.0, r.scale);
  EXPECT_EQ(-1, r.joint);

  q(1) = joints[1].upper - 0.5 * m;  // j2 inside the margin, moving up
  r = jointLimitScale(q, qdot, joints, m);
  EXPECT_NEAR(0.5, r.scale, 1e-12);
  EXPECT_EQ(1, r.joint);
  EXPECT_FALSE(r.at_bound);

  q(1) = joints[1].upper + 0.01;  // past the bound, moving into it: stopped
  r = jointLimitScale(q, qdot, joints, m);
  EXPECT_EQ(0.0, r.scale);
  EXPECT_EQ(1, r.joint);
  EXPECT_TRUE(r.at_bound);

  qdot(1) = -0.1;  // moving away from the bound: free
  r = jointLimitScale(q, qdot, joints, m);
  EXPECT_EQ(1.0, r.scale);

  Eigen::VectorXd q2 = pregraspQ();
  q2(4) = joints[4].lower + 0.03;  // j5 near its lower bound, moving down
  Eigen::VectorXd qd2 = Eigen::VectorXd::Constant(6, -0.1);
  r = jointLimitScale(q2, qd2, joints, m);
  EXPECT_NEAR(0.2, r.scale, 1e-9);
  EXPECT_EQ(4, r.joint);

  // Continuous joints have no bound.
  Eigen::VectorXd q3 = pregraspQ();
  q3(0) = 1e6;
  q3(3) = -1e6;
  const Eigen::VectorXd qd3 = 0.3 * Eigen::VectorXd::Unit(6, 0) - 0.3 * Eigen::VectorXd::Unit(6, 3);
  r = jointLimitScale(q3, qd3, joints, m);
  EXPECT_EQ(1.0, r.scale);
}

// ------------------------------------------------------------------------------------------------
TEST(ServoMonitor, SuccessTimeoutAndLostInputs)
{
  ServoParams p;
  p.lost_abort_time = 0.5;
  ServoMonitor mon(p);
  EXPECT_EQ(StatusCode::IDLE, mon.code());
  EXPECT_FALSE(mon.active());
  InputHealth ok;

  mon.start(10.0, 0.01, 2.0);
  EXPECT_TRUE(mon.active());
  EXPECT_EQ(StatusCode::RUNNING, mon.update(10.1, ok, true, 0.05, 0, false));
  EXPECT_EQ(StatusCode::SUCCESS, mon.update(10.2, ok, true, 0.009, 0, false));
  EXPECT_TRUE(mon.finished());
  EXPECT_EQ(StatusCode::SUCCESS, mon.update(10.3, ok, true, 0.05, 0, false));  // latched

  mon.start(0.0, 0.01, 2.0);
  EXPECT_EQ(StatusCode::RUNNING, mon.update(1.9, ok, true, 0.05, 0, false));
  EXPECT_EQ(StatusCode::SERVO_TIMEOUT, mon.update(2.01, ok, true, 0.05, 0, false));
  EXPECT_NE(std::string::npos, mon.message().find("2 s")) << mon.message();

  mon.start(0.0, 0.01, 20.0);
  InputHealth no_hand;
  no_hand.hand_ok = false;
  EXPECT_EQ(StatusCode::MARKER_LOST, mon.update(0.1, no_hand, true, 0.05, 0, false));
  EXPECT_FALSE(mon.finished());
  EXPECT_EQ(StatusCode::RUNNING, mon.update(0.3, ok, true, 0.05, 0, false));  // resumes
  InputHealth no_target;
  no_target.target_ok = false;
  EXPECT_EQ(StatusCode::NO_TARGET, mon.update(0.4, no_target, false, 0, 0, false));
  EXPECT_EQ(StatusCode::NO_TARGET, mon.update(0.8, no_target, false, 0, 0, false));
  EXPECT_FALSE(mon.finished());
  EXPECT_EQ(StatusCode::NO_TARGET, mon.update(0.95, no_target, false, 0, 0, false));
  EXPECT_TRUE(mon.finished()) << "aborts after lost_abort_time";

  mon.start(0.0, 0.01, 20.0);
  InputHealth no_joints;
  no_joints.joints_ok = false;
  EXPECT_EQ(StatusCode::NO_JOINT_STATE, mon.update(0.1, no_joints, true, 0.05, 0, false));
}

TEST(ServoMonitor, KinematicLimitNeedsStallWhileLimited)
{
  ServoParams p;
  p.limit_window = 1.0;
  p.min_progress = 0.001;
  ServoMonitor mon(p);
  InputHealth ok;

  // Limited but still progressing: keeps running.
  mon.start(0.0, 0.01, 30.0);
  double e = 0.08;
  for (double t = 0.0; t < 3.0; t += 1.0 / 15)
  {
    e -= 0.0005;  // 7.5 mm/s
    EXPECT_EQ(StatusCode::RUNNING, mon.update(t, ok, true, e, 0, true)) << t;
  }
  // Stalled without a limit: keeps running (SERVO_TIMEOUT will end it).
  mon.start(0.0, 0.01, 30.0);
  for (double t = 0.0; t < 3.0; t += 1.0 / 15)
    EXPECT_EQ(StatusCode::RUNNING, mon.update(t, ok, true, 0.05, 0, false));
  // Stalled against a limit: KINEMATIC_LIMIT after the window.
  mon.start(0.0, 0.01, 30.0);
  StatusCode c = StatusCode::RUNNING;
  double t_end = -1;
  for (double t = 0.0; t < 3.0 && c == StatusCode::RUNNING; t += 1.0 / 15)
  {
    c = mon.update(t, ok, true, 0.05 - 1e-5 * t, 0, t > 0.5);
    t_end = t;
  }
  EXPECT_EQ(StatusCode::KINEMATIC_LIMIT, c);
  // Limit on from the first sample after 0.5 s, then one window: between 1.5 s and 1.5 s + 2 frames.
  EXPECT_GE(t_end, 1.5);
  EXPECT_LE(t_end, 1.5 + 2.0 / 15);
}

// ------------------------------------------------------------------------------------------------
// Controller reaction to stale and invalid input: zero immediately, resume, abort.
namespace
{
struct Fixture
{
  ServoParams params;
  ServoController ctl;
  ArmKinematics kin;
  Eigen::Isometry3d T_0_c;
  Eigen::Isometry3d T_c_0;

  explicit Fixture(ServoParams p = ServoParams())
    : params(p), ctl(ServoController::fromUrdf(trueUrdf(), p)), kin(trueUrdf())
  {
    const Eigen::Isometry3d T_b_0 = framePose(trueUrdf(), "base_link", "j2s6s300_link_base");
    const Eigen::Isometry3d T_b_c = framePose(trueUrdf(), "base_link", "camera_rgb_optical_frame");
    T_0_c = T_b_0.inverse() * T_b_c;
    T_c_0 = T_0_c.inverse();
  }

  ServoInput input(double now, const Eigen::VectorXd& q, const Eigen::Vector3d& goal_offset_c)
  {
    ServoInput in;
    in.now = now;
    in.q = q;
    in.joint_stamp = now;
    in.hand_c = T_c_0 * kin.forward(q).translation();
    in.hand_stamp = now;
    in.target_c = in.hand_c + goal_offset_c;
    in.target_stamp = now;
    in.T_0_c = T_0_c;
    return in;
  }
};
}  // namespace

TEST(ServoController, StaleOrInvalidInputGivesZeroImmediately)
{
  ServoParams p;
  p.lost_abort_time = 1.0;
  Fixture f(p);
  std::vector<std::string> logs;
  f.ctl.setLogger([&](LogLevel, const std::string& s) { logs.push_back(s); });
  const Eigen::VectorXd q = pregraspQ();
  const Eigen::Vector3d off(0.03, -0.02, 0.05);

  // Not started: zero command.
  EXPECT_TRUE(f.ctl.update(f.input(0.0, q, off)).qdot.isZero());
  EXPECT_EQ(StatusCode::IDLE, f.ctl.command().code);

  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(0.0));
  const ServoCommand& c0 = f.ctl.update(f.input(0.0, q, off));
  EXPECT_EQ(StatusCode::RUNNING, c0.code);
  EXPECT_GT(c0.qdot.norm(), 1e-3);

  // NaN hand point: zero in this very step.
  ServoInput bad = f.input(0.1, q, off);
  bad.hand_c.x() = std::nan("");
  const ServoCommand& c1 = f.ctl.update(bad);
  EXPECT_TRUE(c1.qdot.isZero());
  EXPECT_EQ(StatusCode::MARKER_LOST, c1.code);
  EXPECT_FALSE(c1.finished);
  EXPECT_NE(std::string::npos, c1.message.find("hand")) << c1.message;

  // Back: moves again.
  EXPECT_GT(f.ctl.update(f.input(0.2, q, off)).qdot.norm(), 1e-3);
  EXPECT_EQ(StatusCode::RUNNING, f.ctl.command().code);

  // Hold ticks keep the command while fresh ...
  EXPECT_GT(f.ctl.hold(0.25, q, 0.25).qdot.norm(), 1e-3);
  EXPECT_GT(f.ctl.hold(0.30, q, 0.30).qdot.norm(), 1e-3);
  // ... and zero it on the first tick after the measurement is older than 0.1 s.
  const ServoCommand& c2 = f.ctl.hold(0.31, q, 0.31);
  EXPECT_TRUE(c2.qdot.isZero());
  EXPECT_EQ(StatusCode::MARKER_LOST, c2.code);

  // Stale target stamp (0.15 s old): NO_TARGET, zero.
  ServoInput stale = f.input(0.4, q, off);
  stale.target_stamp = 0.25;
  EXPECT_TRUE(f.ctl.update(stale).qdot.isZero());
  EXPECT_EQ(StatusCode::NO_TARGET, f.ctl.command().code);

  // Target reported invalid by the localizer.
  ServoInput gone = f.input(0.45, q, off);
  gone.target_valid = false;
  EXPECT_TRUE(f.ctl.update(gone).qdot.isZero());
  EXPECT_EQ(StatusCode::NO_TARGET, f.ctl.command().code);

  // Wrong-size joint state.
  ServoInput short_q = f.input(0.5, q, off);
  short_q.q = q.head(5);
  EXPECT_TRUE(f.ctl.update(short_q).qdot.isZero());
  EXPECT_EQ(StatusCode::NO_JOINT_STATE, f.ctl.command().code);

  // Stale joint state on a hold tick.
  EXPECT_GT(f.ctl.update(f.input(0.6, q, off)).qdot.norm(), 1e-3);
  EXPECT_TRUE(f.ctl.hold(0.61, q, 0.45).qdot.isZero());
  EXPECT_EQ(StatusCode::NO_JOINT_STATE, f.ctl.command().code);

  // Lost for longer than lost_abort_time: aborts with MARKER_LOST and stays at zero.
  ServoInput lost = f.input(0.7, q, off);
  lost.hand_valid = false;
  f.ctl.update(lost);
  lost.now = 1.75;
  lost.joint_stamp = 1.75;
  const ServoCommand& c3 = f.ctl.update(lost);
  EXPECT_EQ(StatusCode::MARKER_LOST, c3.code);
  EXPECT_TRUE(c3.finished);
  EXPECT_TRUE(f.ctl.update(f.input(1.8, q, off)).qdot.isZero());
  EXPECT_FALSE(f.ctl.active());
  EXPECT_FALSE(logs.empty());
}

TEST(ServoController, StopAndInvalidGoal)
{
  Fixture f;
  const Eigen::VectorXd q = pregraspQ();
  ServoGoal g;
  g.stopping_distance = -0.01;
  EXPECT_EQ(StatusCode::INVALID_GOAL, f.ctl.start(0.0, g));
  EXPECT_NE(std::string::npos, f.ctl.command().message.find("'stopping_distance'"));
  EXPECT_FALSE(f.ctl.active());
  EXPECT_TRUE(f.ctl.update(f.input(0.0, q, Eigen::Vector3d(0.05, 0, 0))).qdot.isZero());

  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(0.0));
  EXPECT_GT(f.ctl.update(f.input(0.0, q, Eigen::Vector3d(0.05, 0, 0))).qdot.norm(), 1e-3);
  f.ctl.stop("cancelled");
  EXPECT_EQ(StatusCode::PREEMPTED, f.ctl.code());
  EXPECT_TRUE(f.ctl.command().qdot.isZero());
  EXPECT_TRUE(f.ctl.hold(0.01, q, 0.01).qdot.isZero());

  // An invalid goal while running ends the run too (never keeps moving on the old goal).
  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(1.0));
  EXPECT_GT(f.ctl.update(f.input(1.0, q, Eigen::Vector3d(0.05, 0, 0))).qdot.norm(), 1e-3);
  EXPECT_EQ(StatusCode::INVALID_GOAL, f.ctl.start(1.05, g));
  EXPECT_FALSE(f.ctl.active());
  EXPECT_TRUE(f.ctl.update(f.input(1.1, q, Eigen::Vector3d(0.05, 0, 0))).qdot.isZero());
  EXPECT_EQ(StatusCode::INVALID_GOAL, f.ctl.command().code);
}

// The controller's joint velocity respects the joint speed limits and produces the commanded
// Cartesian direction (J qdot parallel to u0) even when the limits bind.
TEST(ServoController, JointSpeedLimitsKeepCartesianDirection)
{
  ServoParams p;
  p.max_linear_speed = 1.0;  // let the joint limits bind
  p.max_joint_speeds = {0.1, 0.1, 0.1, 0.1, 0.1, 0.1};
  Fixture f(p);
  const Eigen::VectorXd q = pregraspQ();
  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(0.0));
  const ServoCommand& c = f.ctl.update(f.input(0.0, q, Eigen::Vector3d(0.05, -0.03, 0.06)));
  EXPECT_LT(c.joint_speed_scale, 1.0);
  EXPECT_NEAR(0.1, c.qdot.cwiseAbs().maxCoeff(), 1e-9);
  const Eigen::Matrix<double, 6, 1> xdot = f.kin.jacobian(q) * c.qdot;
  EXPECT_NEAR(1.0, xdot.normalized().dot(c.twist.normalized()), 1e-9);
  EXPECT_NEAR(c.joint_speed_scale * c.twist.norm(), xdot.norm(), 1e-9);
}

// A joint parked inside its margin slows the whole motion; at the bound motion into it stops and
// the joint is reported, and the run ends in KINEMATIC_LIMIT.
TEST(ServoController, JointLimitMarginStopsMotionIntoBound)
{
  ServoParams p;
  p.limit_window = 0.5;
  Fixture f(p);
  Eigen::VectorXd q = pregraspQ();
  const double upper = f.kin.joints()[1].upper;
  q(1) = upper - 0.1;  // j2 inside the 0.15 rad margin
  // Goal in the direction j2 moves the hand, so the solution drives j2 into its bound.
  const Eigen::Vector3d dir0 = f.kin.jacobian(q).block<3, 1>(0, 1).normalized();
  const Eigen::Vector3d off_c = f.T_c_0.linear() * (0.06 * dir0);
  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(0.0));

  double t = 0.0, max_q2 = q(1);
  bool saw_limit = false;
  const Eigen::Vector3d goal_c = f.input(0.0, q, off_c).target_c;
  ServoCommand c;
  for (int k = 0; k < 15 * 10 && f.ctl.active(); ++k, t += 1.0 / 15)
  {
    ServoInput in = f.input(t, q, Eigen::Vector3d::Zero());
    in.target_c = goal_c;
    c = f.ctl.update(in);
    if (c.limited_joint == 1)
    {
      saw_limit = true;
      EXPECT_LT(c.joint_limit_scale, 1.0);
    }
    for (int i = 0; i < 7; ++i)  // 100 Hz plant with held command and hold() ticks
    {
      q += c.qdot * 0.01;
      c = f.ctl.hold(t + 0.01 * (i + 1), q, t + 0.01 * (i + 1));
    }
    max_q2 = std::max(max_q2, q(1));
  }
  EXPECT_TRUE(saw_limit);
  EXPECT_LE(max_q2, upper + 1e-9) << "j2 went past its bound";
  EXPECT_GT(max_q2, upper - 0.02) << "j2 should approach the bound";
  EXPECT_EQ(StatusCode::KINEMATIC_LIMIT, f.ctl.code()) << f.ctl.message();
  EXPECT_TRUE(f.ctl.command().qdot.isZero());
}

// At the straight-arm singularity the controller's command is finite, within the joint speed
// limits, flagged as damped, and continuous in q.
TEST(ServoController, BoundedCommandAtSingularity)
{
  Fixture f;
  Eigen::VectorXd q = pregraspQ();
  ASSERT_EQ(StatusCode::RUNNING, f.ctl.start(0.0));
  Eigen::VectorXd prev;
  double worst_jump = 0.0;
  for (double d = -0.1; d <= 0.1 + 1e-12; d += 0.005)
  {
    q(2) = M_PI + d;
    const ServoCommand& c = f.ctl.update(f.input(0.0, q, Eigen::Vector3d(0.0, 0.0, 0.08)));
    ASSERT_TRUE(c.qdot.allFinite());
    for (int i = 0; i < 6; ++i)
      EXPECT_LE(std::abs(c.qdot(i)), f.ctl.jointSpeedLimits()(i) + 1e-12);
    if (std::abs(d) < 1e-9)
    {
      EXPECT_GT(c.damping, 0.0);
      EXPECT_TRUE(c.limit_active);
      EXPECT_LT(c.manipulability, 1e-3);
    }
    if (prev.size())
      worst_jump = std::max(worst_jump, (c.qdot - prev).norm());
    prev = c.qdot;
  }
  EXPECT_LT(worst_jump, 0.3);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
