// Status codes of the visual servo and of the grasp pipeline, with human strings.
//
// This header is the single place where the numeric values live; the GraspObject service/action
// and the servo status message mirror them as int8 constants (tf2_msgs/TF2Error style).
// SUCCESS is 0, failures are negative, non-terminal servo states are positive.
#pragma once

#include <cstdint>

namespace vs_grasping
{
namespace servo
{

enum class StatusCode : std::int8_t
{
  // Non-terminal servo states (never a final result).
  IDLE = 2,     ///< not started, stopped, or finished: the command is zero
  RUNNING = 1,  ///< servoing, the error is decreasing towards the stopping distance

  SUCCESS = 0,  ///< |h - g| below the stopping distance

  // Failures shared with the GraspObject service (same order as in DESIGN.md).
  UNKNOWN_CLASS = -1,    ///< object class not known to the detector
  NOT_DETECTED = -2,     ///< object not found in the camera image
  NO_PREGRASP = -3,      ///< no reachable pregrasp pose
  PLANNING_FAILED = -4,  ///< motion planning to the pregrasp failed
  MARKER_LOST = -5,      ///< the hand (wrist tags) measurement is stale or invalid
  SERVO_TIMEOUT = -6,    ///< the servo did not reach the stopping distance in time
  KINEMATIC_LIMIT = -7,  ///< the error stopped decreasing against a joint limit or a singularity
  GRASP_FAILED = -8,     ///< the object was not held after closing the fingers
  BUSY = -9,             ///< another request is being served
  PREEMPTED = -10,       ///< cancelled by the user

  // Servo-specific failures.
  NO_TARGET = -11,       ///< the target (object point) measurement is stale or invalid
  NO_JOINT_STATE = -12,  ///< the joint positions are stale, invalid or of the wrong size
  INVALID_GOAL = -13,    ///< a servo goal field is out of range
};

/// Upper-case name of a code, e.g. "KINEMATIC_LIMIT" (the constant's name in the .msg files).
const char* toString(StatusCode code);

/// One-line human description of a code, for logs and result messages.
const char* describe(StatusCode code);

/// True for SUCCESS and every failure (code <= 0); false for IDLE and RUNNING.
constexpr bool isResult(StatusCode code) { return static_cast<int>(code) <= 0; }

}  // namespace servo
}  // namespace vs_grasping
