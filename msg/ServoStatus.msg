# State of the visual servo (servo_node, topic `servo_status`, 100 Hz of sim time).
#
# Status codes: the values of vs_grasping::servo::StatusCode (include/vs_grasping/servo_status.h),
# mirrored exactly (checked by the gtest test_servo_status_msg). SUCCESS is 0, failures are
# negative (the first ten are shared with GraspObject), IDLE and RUNNING are positive and never a
# final result. MARKER_LOST / NO_TARGET / NO_JOINT_STATE are also reported while a run waits for
# its input to come back (command zero, `active` true); they become the result after
# ~lost_abort_time.
int8 IDLE=2             # not started, stopped or finished: the command is zero
int8 RUNNING=1          # servoing towards the target
int8 SUCCESS=0          # |h - g| below the stopping distance
int8 UNKNOWN_CLASS=-1   # object class not known to the detector (grasp pipeline)
int8 NOT_DETECTED=-2    # object not found in the camera image (grasp pipeline)
int8 NO_PREGRASP=-3     # no reachable pregrasp pose (grasp pipeline)
int8 PLANNING_FAILED=-4 # motion planning to the pregrasp failed (grasp pipeline)
int8 MARKER_LOST=-5     # the hand (wrist tags) measurement is stale or invalid
int8 SERVO_TIMEOUT=-6   # the stopping distance was not reached within the goal's timeout
int8 KINEMATIC_LIMIT=-7 # the error stopped decreasing against a joint limit or a singularity
int8 GRASP_FAILED=-8    # the object was not held after closing the fingers (grasp pipeline)
int8 BUSY=-9            # another request is being served
int8 PREEMPTED=-10      # cancelled by the user (or replaced by a new goal)
int8 NO_TARGET=-11      # the target (object point) measurement is stale or invalid
int8 NO_JOINT_STATE=-12 # the joint positions are stale, invalid or incomplete
int8 INVALID_GOAL=-13   # a goal field is out of range (the message names it)

Header header               # stamp: sim time of this control tick; frame_id: the camera optical frame
bool active                 # a run is in progress (the command may be non-zero only while code is RUNNING)
int8 code                   # one of the constants above
string code_name            # the constant's name, e.g. "MARKER_LOST"
string message              # human text: why it stopped, which input is stale, ...

geometry_msgs/Vector3 error # h - g in the camera optical frame, m (last evaluated measurement)
float64 error_norm          # |h - g|, m; NaN while unknown
float64 rotation_error      # angle to the desired hand orientation, rad (use_rotation goals; else 0)
float64 manipulability      # sqrt(det(J J^T)) = product of the singular values of J at the last update (m^3 for the 6x6 arm Jacobian)
float64 min_singular_value  # smallest singular value of J, m/rad
float64 damping             # damped-least-squares lambda in use, m/rad (0 = exact pseudo-inverse)
float64 joint_speed_scale   # factor applied to the whole joint velocity vector by the joint speed limits, 0..1
float64 joint_limit_scale   # factor applied by the joint position margins, 0..1
string limited_joint        # joint that set joint_limit_scale < 1; empty if none
bool at_joint_limit         # limited_joint is at its bound (motion into it stopped)

float64 hand_age            # s since the last hand measurement ARRIVED (staleness, see config/servo.yaml); inf if none
float64 target_age          # s since the last target measurement arrived; inf if none
float64 hand_latency        # s, arrival time minus header stamp (capture) of the last hand measurement
float64 target_latency      # s, the same for the target
float64[] velocity          # commanded joint velocities, rad/s, in the order of `joint_names`
string[] joint_names
