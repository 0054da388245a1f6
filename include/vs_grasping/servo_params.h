// Parameters of the visual servo core: one plain struct, read once, validated once.
//
// Units are in every field's comment and in every validation message. The defaults are the
// values servo_node ships (config YAML mirrors them); rationale for the gains is below.
#pragma once

#include <string>
#include <vector>

namespace vs_grasping
{
namespace servo
{

/// Which PBVS task the controller regulates.
enum class ServoMode
{
  /// Reference eq. 5.2: u0 = -k R_c^0 (h^c - g^c); the hand orientation is held at its value
  /// at start() (angular velocity from orientation_hold_gain, 0 gives the reference's w = 0).
  TRANSLATION,
  /// Translation as above plus theta-u rotation of the hand towards the desired orientation
  /// (given in the camera optical frame, e.g. the pregrasp's grasp orientation).
  FULL_POSE,
};

struct ServoParams
{
  // --- kinematic model -------------------------------------------------------------------------
  std::string root_link = "j2s6s300_link_base";  ///< arm root frame 0 of the KDL chain
  std::string tip_link = "hand_tool";            ///< the hand point h

  // --- control law -----------------------------------------------------------------------------
  ServoMode mode = ServoMode::TRANSLATION;
  /// Proportional gain k, 1/s. Default 3: the command is recomputed at the 15 Hz camera rate and
  /// held (zero-order hold, ~33 ms average delay) and tag detection adds ~50 ms, so the loop sees
  /// an effective delay tau ~ 0.085 s. A delayed P loop is free of overshoot for k*tau < 1/e
  /// (k < 4.4) and oscillates beyond; the reference's k = 12 gives k*tau ~ 1 (under-damped,
  /// hidden by speed saturation). k = 3 still reaches 1 cm from 8 cm in about 1 s at 0.1 m/s.
  double gain = 3.0;
  /// Use vpAdaptiveGain lambda(|e|) = (l0 - linf) exp(-l0' |e| / (l0 - linf)) + linf instead
  /// of the constant gain (|e| in m).
  bool adaptive_gain = false;
  double gain_at_zero = 4.0;         ///< l0, 1/s (keep < 4.4, see gain)
  double gain_at_infinity = 2.0;     ///< linf, 1/s
  double gain_slope_at_zero = 40.0;  ///< l0', 1/(s m)
  double rotation_gain = 2.0;            ///< theta-u gain in FULL_POSE mode, 1/s
  double orientation_hold_gain = 1.0;    ///< hold term in TRANSLATION mode, 1/s (0 = pure w = 0)

  // --- Cartesian limits (applied to u0 before the inverse kinematics) ---------------------------
  double max_linear_speed = 0.10;   ///< m/s, |v| of the hand point (Kinova spec max 0.2)
  double max_angular_speed = 0.5;   ///< rad/s, |w| of the hand

  // --- inverse differential kinematics ---------------------------------------------------------
  /// Damped least squares (Maciejewski/Nakamura): damping lambda^2 = (1 - (s_min/eps)^2) lmax^2
  /// when the smallest singular value s_min < eps, else 0 (exact SVD pseudo-inverse, eq. 5.3).
  double singular_value_threshold = 0.05;  ///< eps, m/rad (singular values of the 6xN Jacobian)
  double max_damping = 0.05;               ///< lmax, m/rad

  // --- joint limits ----------------------------------------------------------------------------
  /// Per-joint speed limits, rad/s, in chain order; empty = the URDF <limit velocity>.
  std::vector<double> max_joint_speeds;
  /// Fraction of the joint speed limits actually used, 0..1 (the whole vector is scaled).
  double joint_speed_fraction = 1.0;
  /// Margin inside a joint's position bound, rad: motion towards the bound is slowed linearly
  /// across the margin (whole vector scaled) and stopped at the bound.
  double joint_limit_margin = 0.15;

  // --- termination -----------------------------------------------------------------------------
  double stopping_distance = 0.01;   ///< m, SUCCESS when |h - g| is below it
  double stopping_angle = 0.05;      ///< rad, FULL_POSE also needs the rotation error below it
  double servo_timeout = 30.0;       ///< s, SERVO_TIMEOUT after this long without SUCCESS
  double measurement_timeout = 0.1;  ///< s, hand/target/joint inputs older than this are stale
  double lost_abort_time = 2.0;      ///< s, give up (MARKER_LOST / NO_TARGET) after this long stale
  double limit_window = 1.0;         ///< s, a limit active this long without progress -> KINEMATIC_LIMIT
  double min_progress = 0.001;       ///< m, error decrease that counts as progress within limit_window

  /// Empty when every field is in range, else a message naming the first bad field, its value
  /// and unit, e.g. "servo parameter 'gain' = -1 is out of range: must be > 0 (1/s)".
  std::string validate() const;
  /// Throws std::invalid_argument with validate()'s message when a field is out of range.
  void validateOrThrow() const;
};

/// Per-run options (the action goal). Build one with ServoGoal::fromParams(params).
struct ServoGoal
{
  double stopping_distance = 0.01;  ///< m, > 0
  double timeout = 30.0;            ///< s, > 0
  bool use_rotation = false;        ///< true: FULL_POSE mode, false: TRANSLATION mode

  /// The parameters' stopping distance, servo_timeout and mode.
  static ServoGoal fromParams(const ServoParams& p);
  /// Empty when valid, else a message naming the bad field and its unit.
  std::string validate() const;
};

}  // namespace servo
}  // namespace vs_grasping
