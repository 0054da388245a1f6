// The PBVS control law and the limits applied to its output, as plain functions.
//
// Frames: "c" is the camera optical frame (z forward), "0" the arm root frame
// (j2s6s300_link_base), "h" the hand_tool frame. R_0_c is the rotation of the camera frame in
// frame 0 (the rotation part of T_c^0: p^0 = R_0_c p^c + t). The algebra uses ViSP
// (vpColVector, vpRotationMatrix, vpThetaUVector); inputs and outputs are Eigen.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "vs_grasping/arm_kinematics.h"

namespace vs_grasping
{
namespace servo
{

/// Reference eq. 5.2, linear part: v^0 = -k R_c^0 (h^c - g^c), m/s in frame 0.
/// h_c: hand point in the camera optical frame, m; g_c: goal point there, m; gain k: 1/s.
/// Only the rotation of T_c^0 enters, and h, g are measured by the same camera, so the
/// equilibrium h = g does not depend on the arm or camera calibration.
Eigen::Vector3d translationLaw(const Eigen::Matrix3d& R_0_c, const Eigen::Vector3d& h_c,
                               const Eigen::Vector3d& g_c, double gain);

/// Theta-u rotation law: w^0 = k R_c^0 thetaU(R_c_hd R_c_h^T), rad/s in frame 0, which turns
/// the hand (orientation R_c_h in the camera frame) towards the desired R_c_hd.
Eigen::Vector3d rotationLaw(const Eigen::Matrix3d& R_0_c, const Eigen::Matrix3d& R_c_h,
                            const Eigen::Matrix3d& R_c_hd, double gain);

/// Orientation hold: w^0 = k thetaU(R_0_hold R_0_h^T), rad/s in frame 0, from the arm's forward
/// kinematics (relative, so calibration-free): keeps the hand at the orientation it had at start.
Eigen::Vector3d orientationHoldLaw(const Eigen::Matrix3d& R_0_h, const Eigen::Matrix3d& R_0_hold,
                                   double gain);

/// Theta-u vector (unit axis times angle, rad) of a rotation matrix (vpThetaUVector).
Eigen::Vector3d thetaU(const Eigen::Matrix3d& R);

/// Scales v so that |v| <= max_norm, keeping its direction. Returns the scale applied (<= 1).
double saturateNorm(Eigen::Vector3d& v, double max_norm);

/// Scales the WHOLE joint velocity vector (never single joints, so the Cartesian direction is
/// kept) so that |qdot_i| <= max_speeds_i (rad/s) for every joint. Returns the scale (<= 1).
double scaleToJointSpeedLimits(Eigen::VectorXd& qdot, const Eigen::VectorXd& max_speeds);

/// Result of jointLimitScale().
struct JointLimitScale
{
  double scale = 1.0;     ///< in [0, 1], factor for the whole joint velocity vector
  int joint = -1;         ///< index of the joint that set it, -1 when scale = 1
  bool at_bound = false;  ///< that joint is at (or past) its bound: motion into it stopped
};

/// Slows the motion towards a joint position bound and stops motion into it: for each bounded
/// joint i whose qdot_i points towards a bound at distance d_i (rad) inside the margin (rad),
/// f_i = clamp(d_i / margin, 0, 1); the whole vector is scaled by min_i f_i. Motion away from a
/// bound is never limited, so an arm parked on a bound can leave it.
JointLimitScale jointLimitScale(const Eigen::VectorXd& q, const Eigen::VectorXd& qdot,
                                const std::vector<JointInfo>& joints, double margin);

}  // namespace servo
}  // namespace vs_grasping
