"""The grasp state as a few lines of text for a viewer (RViz's text marker), ROS-free.

`state_text` turns grasp_manager/state's fields into what a person watching the robot wants:
the request, the state it is in, how it got there, recoveries so far, and the last message
(cut to a readable length).
"""

MESSAGE_CHARS = 70          # a text marker does not wrap: longer messages are cut with "..."


def state_text(active: bool, object_class: str, state: str, previous_state: str,
               previous_outcome: str, message: str, recoveries: int) -> str:
    if not active:
        head = "grasp_manager: idle"
        if previous_state:
            head += " (last: %s -> %s)" % (previous_state, previous_outcome or "?")
    else:
        head = "grasp %s: %s" % (object_class or "?", state or "?")
        if previous_state:
            head += "  (after %s: %s)" % (previous_state, previous_outcome or "?")
    lines = [head]
    if recoveries:
        lines.append("recoveries: %d" % recoveries)
    msg = " ".join((message or "").split())
    if msg:
        lines.append(msg if len(msg) <= MESSAGE_CHARS else msg[:MESSAGE_CHARS - 3] + "...")
    return "\n".join(lines)
