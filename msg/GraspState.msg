# State introspection of grasp_manager (topic grasp_manager/state, latched): published on every
# state change and at the end of a request.
Header header
bool active               # a request is being served
string object_class
string state              # active state ("" when idle)
string previous_state
string previous_outcome   # outcome the previous state returned
string message
int32 recoveries
