"""ROS-free: has servo_node received the servo target that was just published? (issue 18)

Why: before a servo run the grasp node publishes the (possibly just changed: two-stage approach)
held servo goal and must not start the run before servo_node has it, or the run would judge the
stage by the old goal. It used to sleep a fixed 0.2 s of sim time for that, twice per grasp.
servo_node's `servo_status` (100 Hz of sim time, also while idle) says when its last target
arrived and how old that message's header stamp was then: status stamp - target_age -
target_latency is the header stamp of the last target it received. So the wait ends as soon as
servo_node reports a target stamped at or after the one published (usually 1-2 status periods).

For that to mean "the new goal", held-goal stamps must grow strictly: `HeldStamps.next` gives
each held publication a stamp above the previous one (by STAMP_STEP at most when the sim clock
has not ticked between two of them, far below servo_node's future-stamp allowance), and a
publication stamped after the goal changed was computed after the change.
"""
import math
import threading

STAMP_STEP = 1e-6       # s, the least step between two held-goal stamps
STAMP_TOLERANCE = 5e-7  # s, rounding of the reconstructed stamp (ns stamps, double arithmetic)


class HeldStamps:
    """Strictly increasing stamps (s) for the held servo goal's messages."""

    def __init__(self):
        self._lock = threading.Lock()
        self._last = -math.inf

    def next(self, now):
        """The stamp (s) for a message published at `now` (s): now, or just above the last."""
        with self._lock:
            self._last = max(float(now), self._last + STAMP_STEP)
            return self._last


class TargetDelivery:
    """The header stamp (s) of the last target servo_node received, from its servo_status."""

    def __init__(self):
        self._lock = threading.Lock()
        self._received = -math.inf

    def on_status(self, status_stamp, target_age, target_latency):
        """One servo_status: its stamp (s), target_age and target_latency (s; inf / NaN when
        servo_node has no target yet)."""
        received = status_stamp - target_age - target_latency
        with self._lock:
            self._received = received if math.isfinite(received) else -math.inf

    @property
    def received_stamp(self):
        """Header stamp (s) of the last target servo_node reported, -inf if none."""
        with self._lock:
            return self._received

    def has(self, sent_stamp):
        """True once servo_node reports a target stamped at or after `sent_stamp` (s)."""
        return self.received_stamp >= sent_stamp - STAMP_TOLERANCE
