// Kinematic chain of the arm (root frame 0 -> hand point) built from a URDF string with
// kdl_parser: forward kinematics and the geometric Jacobian with KDL's solvers. No ROS types.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace KDL
{
class Chain;
class ChainFkSolverPos_recursive;
class ChainJntToJacSolver;
class JntArray;
class Jacobian;
}  // namespace KDL

namespace vs_grasping
{
namespace servo
{

/// Position and speed limits of one moving joint of the chain, from its URDF <joint>.
struct JointInfo
{
  std::string name;
  bool continuous = false;  ///< no position bounds (lower/upper are -inf/+inf)
  double lower = -std::numeric_limits<double>::infinity();  ///< rad (m for prismatic)
  double upper = std::numeric_limits<double>::infinity();   ///< rad (m for prismatic)
  double max_speed = std::numeric_limits<double>::infinity();  ///< rad/s; URDF velocity, inf if 0
};

using Jacobian6 = Eigen::Matrix<double, 6, Eigen::Dynamic>;

class ArmKinematics
{
public:
  /// Parses the URDF (XML text) and extracts the chain root_link -> tip_link.
  /// Throws std::runtime_error naming the missing link or the parse failure.
  ArmKinematics(const std::string& urdf_xml, const std::string& root_link = "j2s6s300_link_base",
                const std::string& tip_link = "hand_tool");
  ~ArmKinematics();
  ArmKinematics(ArmKinematics&&) noexcept;
  ArmKinematics& operator=(ArmKinematics&&) noexcept;
  ArmKinematics(const ArmKinematics&) = delete;
  ArmKinematics& operator=(const ArmKinematics&) = delete;

  /// Number of moving joints in the chain (6 for the j2s6s300).
  int numJoints() const { return static_cast<int>(joints_.size()); }
  /// Moving joints in chain order (the order of q everywhere in the core).
  const std::vector<JointInfo>& joints() const { return joints_; }
  const std::string& rootLink() const { return root_; }
  const std::string& tipLink() const { return tip_; }

  /// Pose of the tip frame (hand_tool) in the root frame 0, T_tip^0, for joint positions q (rad).
  Eigen::Isometry3d forward(const Eigen::VectorXd& q) const;

  /// Geometric Jacobian at q: rows [v; w] of the tip origin, expressed in the root frame
  /// (m/s and rad/s per rad/s), KDL's ChainJntToJacSolver. J is resized to 6 x numJoints().
  void jacobian(const Eigen::VectorXd& q, Jacobian6& J) const;
  Jacobian6 jacobian(const Eigen::VectorXd& q) const
  {
    Jacobian6 J;
    jacobian(q, J);
    return J;
  }

private:
  std::string root_, tip_;
  std::vector<JointInfo> joints_;
  std::unique_ptr<KDL::Chain> chain_;
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk_;
  std::unique_ptr<KDL::ChainJntToJacSolver> jac_;
  std::unique_ptr<KDL::JntArray> q_kdl_;    // workspace (the solvers are not thread-safe anyway)
  std::unique_ptr<KDL::Jacobian> J_kdl_;    // workspace
};

/// Pose of frame `tip_link` in frame `root_link` of a URDF with every joint between them at
/// the given positions (names -> rad; missing joints at 0). A helper for tests and tools that need
/// e.g. T_camera^base through the head pan joint. Throws std::runtime_error like ArmKinematics.
Eigen::Isometry3d framePose(const std::string& urdf_xml, const std::string& root_link,
                            const std::string& tip_link,
                            const std::vector<std::pair<std::string, double>>& joint_positions = {});

}  // namespace servo
}  // namespace vs_grasping
