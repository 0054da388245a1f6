#include "vs_grasping/servo_status.h"

namespace vs_grasping
{
namespace servo
{

const char* toString(StatusCode code)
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

const char* describe(StatusCode code)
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

}  // namespace servo
}  // namespace vs_grasping
