// KDL chain from a URDF string (urdfdom parser + kdl_parser::treeFromUrdfModel), FK, Jacobian.
#include "vs_grasping/arm_kinematics.h"

#include <cmath>
#include <stdexcept>

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <kdl/tree.hpp>
#include <kdl_parser/kdl_parser.hpp>
#include <urdf_parser/urdf_parser.h>

namespace vs_grasping
{
namespace servo
{

namespace
{
Eigen::Isometry3d toEigen(const KDL::Frame& f)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
  {
    for (int c = 0; c < 3; ++c)
      T.linear()(r, c) = f.M(r, c);
    T.translation()(r) = f.p(r);
  }
  return T;
}

// KDL ignores the inertia of the tree's root link and kdl_parser warns about it (through
// rosconsole) on every parse; the robot's base_link has one, so drop it before converting.
bool buildTree(urdf::ModelInterface& model, KDL::Tree& tree)
{
  if (model.root_link_)
    model.root_link_->inertial.reset();
  return kdl_parser::treeFromUrdfModel(model, tree);
}
}  // namespace

ArmKinematics::ArmKinematics(const std::string& urdf_xml, const std::string& root_link,
                             const std::string& tip_link)
  : root_(root_link), tip_(tip_link)
{
  urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(urdf_xml);
  if (!model)
    throw std::runtime_error("ArmKinematics: could not parse the URDF (" +
                             std::to_string(urdf_xml.size()) + " bytes of XML)");
  KDL::Tree tree;
  if (!buildTree(*model, tree))
    throw std::runtime_error("ArmKinematics: kdl_parser could not build a KDL tree from the URDF");
  for (const std::string& link : {root_link, tip_link})
    if (tree.getSegments().find(link) == tree.getSegments().end())
      throw std::runtime_error("ArmKinematics: link '" + link + "' is not in the URDF of robot '" +
                               model->getName() + "'");
  chain_ = std::make_unique<KDL::Chain>();
  if (!tree.getChain(root_link, tip_link, *chain_))
    throw std::runtime_error("ArmKinematics: no chain from '" + root_link + "' to '" + tip_link +
                             "' in the URDF");

  for (unsigned i = 0; i < chain_->getNrOfSegments(); ++i)
  {
    const KDL::Joint& kj = chain_->getSegment(i).getJoint();
    if (kj.getType() == KDL::Joint::None)
      continue;
    JointInfo info;
    info.name = kj.getName();
    urdf::JointConstSharedPtr uj = model->getJoint(info.name);
    if (uj)
    {
      info.continuous = (uj->type == urdf::Joint::CONTINUOUS);
      if (uj->limits)
      {
        if (!info.continuous && uj->type != urdf::Joint::FLOATING && uj->type != urdf::Joint::PLANAR &&
            uj->limits->upper > uj->limits->lower)
        {
          info.lower = uj->limits->lower;
          info.upper = uj->limits->upper;
        }
        if (uj->limits->velocity > 0.0)
          info.max_speed = uj->limits->velocity;
      }
    }
    joints_.push_back(info);
  }
  if (joints_.empty())
    throw std::runtime_error("ArmKinematics: the chain from '" + root_link + "' to '" + tip_link +
                             "' has no moving joint");

  fk_ = std::make_unique<KDL::ChainFkSolverPos_recursive>(*chain_);
  jac_ = std::make_unique<KDL::ChainJntToJacSolver>(*chain_);
  q_kdl_ = std::make_unique<KDL::JntArray>(chain_->getNrOfJoints());
  J_kdl_ = std::make_unique<KDL::Jacobian>(chain_->getNrOfJoints());
}

ArmKinematics::~ArmKinematics() = default;
ArmKinematics::ArmKinematics(ArmKinematics&&) noexcept = default;
ArmKinematics& ArmKinematics::operator=(ArmKinematics&&) noexcept = default;

Eigen::Isometry3d ArmKinematics::forward(const Eigen::VectorXd& q) const
{
  if (q.size() != numJoints())
    throw std::invalid_argument("ArmKinematics::forward: q has " + std::to_string(q.size()) +
                                " entries, the chain has " + std::to_string(numJoints()) + " joints");
  q_kdl_->data = q;
  KDL::Frame f;
  if (fk_->JntToCart(*q_kdl_, f) < 0)
    throw std::runtime_error("ArmKinematics::forward: KDL forward kinematics failed");
  return toEigen(f);
}

void ArmKinematics::jacobian(const Eigen::VectorXd& q, Jacobian6& J) const
{
  if (q.size() != numJoints())
    throw std::invalid_argument("ArmKinematics::jacobian: q has " + std::to_string(q.size()) +
                                " entries, the chain has " + std::to_string(numJoints()) + " joints");
  q_kdl_->data = q;
  if (jac_->JntToJac(*q_kdl_, *J_kdl_) < 0)
    throw std::runtime_error("ArmKinematics::jacobian: KDL Jacobian solver failed");
  J = J_kdl_->data;
}

Eigen::Isometry3d framePose(const std::string& urdf_xml, const std::string& root_link,
                            const std::string& tip_link,
                            const std::vector<std::pair<std::string, double>>& joint_positions)
{
  urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(urdf_xml);
  if (!model)
    throw std::runtime_error("framePose: could not parse the URDF");
  KDL::Tree tree;
  if (!buildTree(*model, tree))
    throw std::runtime_error("framePose: kdl_parser could not build a KDL tree from the URDF");
  KDL::Chain chain;
  if (!tree.getChain(root_link, tip_link, chain))
    throw std::runtime_error("framePose: no chain from '" + root_link + "' to '" + tip_link + "'");
  KDL::JntArray q(chain.getNrOfJoints());
  unsigned j = 0;
  for (unsigned i = 0; i < chain.getNrOfSegments(); ++i)
  {
    const KDL::Joint& kj = chain.getSegment(i).getJoint();
    if (kj.getType() == KDL::Joint::None)
      continue;
    for (const auto& np : joint_positions)
      if (np.first == kj.getName())
        q(j) = np.second;
    ++j;
  }
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::Frame f;
  if (fk.JntToCart(q, f) < 0)
    throw std::runtime_error("framePose: KDL forward kinematics failed");
  return toEigen(f);
}

}  // namespace servo
}  // namespace vs_grasping
