// Damped SVD pseudo-inverse (reference eq. 5.3) and the damping schedule near singularities.
#include "vs_grasping/damped_pseudo_inverse.h"

#include <algorithm>
#include <cmath>

namespace vs_grasping
{
namespace servo
{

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

}  // namespace servo
}  // namespace vs_grasping
