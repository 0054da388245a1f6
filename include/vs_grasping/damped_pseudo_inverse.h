// SVD pseudo-inverse of a Jacobian (reference eq. 5.3: J = U S V^T, J+ = V S+ U^T) that turns
// into damped least squares near singularities, and the manipulability measure.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>

namespace vs_grasping
{
namespace servo
{

/// Damping lambda for the smallest singular value s_min (Maciejewski & Klein 1988, Nakamura):
/// lambda^2 = (1 - (s_min / threshold)^2) * max_damping^2 for s_min < threshold, else 0.
/// Continuous in s_min, so the joint velocities vary smoothly through the singular region.
double dampingForSingularValue(double s_min, double threshold, double max_damping);

/// Computes and holds the SVD of J (m x n, any shape) and its damped pseudo-inverse
///   J# = sum_i  s_i / (s_i^2 + lambda^2)  v_i u_i^T,
/// which is the exact Moore-Penrose inverse V S^-1 U^T when lambda = 0 (singular values below
/// a tiny rank tolerance are treated as zero). Reuse one object to avoid allocations.
class DampedPseudoInverse
{
public:
  DampedPseudoInverse() = default;
  /// threshold, max_damping in the units of J's singular values (m/rad for an arm Jacobian).
  DampedPseudoInverse(double threshold, double max_damping)
    : threshold_(threshold), max_damping_(max_damping)
  {
  }
  void setDamping(double threshold, double max_damping)
  {
    threshold_ = threshold;
    max_damping_ = max_damping;
  }

  /// Decomposes J. After this, the accessors below describe J.
  void compute(const Eigen::MatrixXd& J);

  /// x = J# b (b has J.rows() entries); does not form J#.
  void solve(const Eigen::VectorXd& b, Eigen::VectorXd& x) const;
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const
  {
    Eigen::VectorXd x;
    solve(b, x);
    return x;
  }
  /// The n x m matrix J#.
  Eigen::MatrixXd matrix() const;

  /// Singular values, descending.
  const Eigen::VectorXd& singularValues() const { return svd_.singularValues(); }
  double minSingularValue() const { return s_min_; }
  /// The lambda used (0: exact pseudo-inverse).
  double damping() const { return lambda_; }
  bool damped() const { return lambda_ > 0.0; }
  /// Yoshikawa's manipulability sqrt(det(J J^T)) = product of the singular values when
  /// rows <= cols, else 0.
  double manipulability() const { return manipulability_; }

private:
  double threshold_ = 0.05;
  double max_damping_ = 0.05;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd_;
  Eigen::VectorXd inv_s_;   // s_i / (s_i^2 + lambda^2)
  mutable Eigen::VectorXd tmp_;
  double s_min_ = 0.0;
  double lambda_ = 0.0;
  double manipulability_ = 0.0;
};

}  // namespace servo
}  // namespace vs_grasping
