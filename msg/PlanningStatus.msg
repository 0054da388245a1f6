# Status of the mapping and pregrasp planning services/actions; every reply carries one plus a
# human-readable message. SUCCESS is 0, failures are negative. These are the planning nodes' own
# codes, not GraspObject's: only NO_PREGRASP (-3) and PLANNING_FAILED (-4) mean the same there;
# -1, -2, -5, -6 and -7 mean different things (GraspObject's UNKNOWN_CLASS, NOT_DETECTED,
# MARKER_LOST, SERVO_TIMEOUT, KINEMATIC_LIMIT). grasp_manager turns a planning reply into its
# own result (executive/grasp_states.py, MoveToPregrasp): PLANNING_FAILED or EXECUTION_FAILED for
# a chosen candidate -> the next candidate; NO_PREGRASP -> NO_PREGRASP; PREEMPTED -> PREEMPTED;
# anything else -> PLANNING_FAILED.
int8 SUCCESS=0
int8 INVALID_REQUEST=-1   # bad field: NaN point, unknown frame, negative radius, ...; or busy
int8 NO_MAP=-2            # no depth frame integrated yet / map service unreachable
int8 NO_PREGRASP=-3       # no candidate pregrasp is reachable, tag-visible and collision-free
int8 PLANNING_FAILED=-4   # RRT-Connect found no collision-free path in time
int8 EXECUTION_FAILED=-5  # the trajectory action failed or the arm did not arrive
int8 PREEMPTED=-6         # the action was cancelled; a moving arm was stopped
int8 IO_ERROR=-7          # file could not be written
int8 code
string message
