# Status of the mapping and pregrasp planning services/actions; every reply carries one plus a
# human-readable message. Codes follow GraspObject's: SUCCESS 0, failures negative.
int8 SUCCESS=0
int8 INVALID_REQUEST=-1   # bad field: NaN point, unknown frame, negative radius, ...
int8 NO_MAP=-2            # no depth frame integrated yet / map service unreachable
int8 NO_PREGRASP=-3       # no candidate pregrasp is reachable, tag-visible and collision-free
int8 PLANNING_FAILED=-4   # RRT-Connect found no collision-free path in time
int8 EXECUTION_FAILED=-5  # the trajectory action failed or the arm did not arrive
int8 PREEMPTED=-6
int8 IO_ERROR=-7          # file could not be written
int8 code
string message
