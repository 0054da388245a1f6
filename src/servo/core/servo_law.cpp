// PBVS law (eq. 5.2) in ViSP algebra behind an Eigen interface, and the limits on its output.
#include "vs_grasping/servo_law.h"

#include <cmath>

#include <visp3/core/vpColVector.h>
#include <visp3/core/vpRotationMatrix.h>
#include <visp3/core/vpThetaUVector.h>

namespace vs_grasping
{
namespace servo
{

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

}  // namespace servo
}  // namespace vs_grasping
