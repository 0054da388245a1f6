# Status codes shared by the simulator's services and actions; every reply carries one plus a
# human-readable message. SUCCESS is 0; positive codes are benign outcomes, negative ones failures.
int8 SUCCESS=0
int8 STALLED=1            # fingers stopped on contact before their goal (normal when grasping)
int8 INVALID_REQUEST=-1   # wrong joint count or names, NaN, out-of-limit target, bad field
int8 UNKNOWN_OBJECT=-2    # object id not in the simulator's catalogue
int8 NOT_FOUND=-3         # no body of that name
int8 TOLERANCE_VIOLATED=-4
int8 PREEMPTED=-5
int8 code
string message
