// Termination logic of one servo run as a small state object: SUCCESS, KINEMATIC_LIMIT,
// SERVO_TIMEOUT, and MARKER_LOST / NO_TARGET / NO_JOINT_STATE while inputs are stale (terminal
// after lost_abort_time). Time is passed in (s); there is no clock inside.
#pragma once

#include <string>

#include "vs_grasping/servo_params.h"
#include "vs_grasping/servo_status.h"

namespace vs_grasping
{
namespace servo
{

/// Which inputs are usable at this instant (fresh and finite).
struct InputHealth
{
  bool joints_ok = true;
  bool hand_ok = true;
  bool target_ok = true;
  bool ok() const { return joints_ok && hand_ok && target_ok; }
};

class ServoMonitor
{
public:
  /// Reads lost_abort_time, limit_window, min_progress, stopping_angle from params.
  explicit ServoMonitor(const ServoParams& params = ServoParams());

  /// Starts a run at time now (s) with the goal's stopping distance (m) and timeout (s).
  /// check_angle (FULL_POSE): SUCCESS also requires rotation_error < params.stopping_angle.
  void start(double now, double stopping_distance, double timeout, bool check_angle = false);
  /// Ends the run with the given result (e.g. PREEMPTED) unless it already ended.
  void finish(StatusCode code, const std::string& message);
  /// Records a result in place of a run (e.g. INVALID_GOAL), ending any run in progress.
  void reject(StatusCode code, const std::string& message);

  /// One step. error_norm: |h - g| in m, rotation_error: rad (or 0), only read when `measured`
  /// (a new measurement was evaluated; hold ticks pass false). limit_active: a joint limit
  /// scaling or singularity damping shaped the command; limit_reason says which (goes into the
  /// KINEMATIC_LIMIT message). Returns the current code.
  StatusCode update(double now, const InputHealth& health, bool measured, double error_norm,
                    double rotation_error, bool limit_active,
                    const std::string& limit_reason = std::string());

  /// Started and not finished: the command may be non-zero only while this holds and
  /// code() == RUNNING.
  bool active() const { return started_ && !finished_; }
  bool finished() const { return finished_; }
  StatusCode code() const { return code_; }
  /// Human message for the current code (why it stopped, which input is stale, ...).
  const std::string& message() const { return message_; }
  /// Smallest error seen in this run, m.
  double bestError() const { return best_error_; }
  double startTime() const { return t_start_; }

private:
  void set(StatusCode code, const std::string& message);

  ServoParams params_;
  bool check_angle_ = false;
  double stopping_distance_ = 0.01;
  double timeout_ = 30.0;
  bool started_ = false;
  bool finished_ = false;
  StatusCode code_ = StatusCode::IDLE;
  std::string message_ = describe(StatusCode::IDLE);
  double t_start_ = 0.0;
  double lost_since_ = -1.0;   // < 0: inputs healthy
  bool lost_ = false;
  double best_error_ = 0.0;
  double t_progress_ = 0.0;
  bool limit_on_ = false;
  double limit_since_ = 0.0;
};

}  // namespace servo
}  // namespace vs_grasping
