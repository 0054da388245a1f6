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
constexpr const char* toString(StatusCode code)
{
  switch (code)
  {
    case StatusCode::IDLE: return "IDLE";
    case StatusCode::RUNNING: return "RUNNING";
    case StatusCode::SUCCESS: return "SUCCESS";
    case StatusCode::UNKNOWN_CLASS: return "UNKNOWN_CLASS";
    case StatusCode::NOT_DETECTED: return "NOT_DETECTED";
    case StatusCode::NO_PREGRASP: return "NO_PREGRASP";
    case StatusCode::PLANNING_FAILED: return "PLANNING_FAILED";
    case StatusCode::MARKER_LOST: return "MARKER_LOST";
    case StatusCode::SERVO_TIMEOUT: return "SERVO_TIMEOUT";
    case StatusCode::KINEMATIC_LIMIT: return "KINEMATIC_LIMIT";
    case StatusCode::GRASP_FAILED: return "GRASP_FAILED";
    case StatusCode::BUSY: return "BUSY";
    case StatusCode::PREEMPTED: return "PREEMPTED";
    case StatusCode::NO_TARGET: return "NO_TARGET";
    case StatusCode::NO_JOINT_STATE: return "NO_JOINT_STATE";
    case StatusCode::INVALID_GOAL: return "INVALID_GOAL";
  }
  return "UNKNOWN_CODE";
}

/// One-line human description of a code, for logs and result messages.
constexpr const char* describe(StatusCode code)
{
  switch (code)
  {
    case StatusCode::IDLE: return "servo idle, command is zero";
    case StatusCode::RUNNING: return "servoing towards the target";
    case StatusCode::SUCCESS: return "hand point within the stopping distance of the target";
    case StatusCode::UNKNOWN_CLASS: return "object class not known to the detector";
    case StatusCode::NOT_DETECTED: return "object not detected";
    case StatusCode::NO_PREGRASP: return "no reachable pregrasp pose";
    case StatusCode::PLANNING_FAILED: return "motion planning failed";
    case StatusCode::MARKER_LOST: return "hand markers lost (measurement stale or invalid)";
    case StatusCode::SERVO_TIMEOUT: return "servo did not converge in time";
    case StatusCode::KINEMATIC_LIMIT: return "error stopped decreasing against a joint limit or singularity";
    case StatusCode::GRASP_FAILED: return "object not held after closing the gripper";
    case StatusCode::BUSY: return "busy with another request";
    case StatusCode::PREEMPTED: return "preempted";
    case StatusCode::NO_TARGET: return "target lost (measurement stale or invalid)";
    case StatusCode::NO_JOINT_STATE: return "joint state stale, invalid or of the wrong size";
    case StatusCode::INVALID_GOAL: return "servo goal out of range";
  }
  return "unknown status code";
}

/// True for SUCCESS and every failure (code <= 0); false for IDLE and RUNNING.
constexpr bool isResult(StatusCode code) { return static_cast<int>(code) <= 0; }

}  // namespace servo
}  // namespace vs_grasping
