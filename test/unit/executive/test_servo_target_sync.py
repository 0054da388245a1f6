"""Has servo_node received the servo goal just published (executive.servo_target_sync), no ROS
master: servo_status's target_age / target_latency as servo_node fills them (status stamp t,
arrival a, header stamp s: age = t - a, latency = a - s), at sim times like a long run's."""
import math

import pytest

from vs_grasping.executive.servo_target_sync import STAMP_STEP, HeldStamps, TargetDelivery


def status_of(delivery, t, arrival, stamp):
    delivery.on_status(t, t - arrival, arrival - stamp)


@pytest.mark.parametrize("base", [0.0, 12.345678, 3600.25, 86400.000001])
def test_reported_once_servo_node_has_that_target(base):
    d = TargetDelivery()
    assert not d.has(base)                              # nothing yet
    d.on_status(base, math.inf, math.nan)               # servo_node without a target: inf / NaN
    assert d.received_stamp == -math.inf and not d.has(base)
    old, new = base + 0.10, base + 0.30
    status_of(d, base + 0.31, arrival=base + 0.105, stamp=old)    # still the old goal
    assert not d.has(new)
    status_of(d, base + 0.32, arrival=base + 0.305, stamp=new)    # the new one arrived
    assert d.has(new) and abs(d.received_stamp - new) < 1e-9
    # a later held publication (stamped later, the same new goal) counts as well
    status_of(d, base + 0.40, arrival=base + 0.39, stamp=base + 0.38)
    assert d.has(new)
    # one STAMP_STEP apart is told apart: the message just before ours is not ours
    status_of(d, base + 0.50, arrival=base + 0.45, stamp=new - STAMP_STEP)
    assert not d.has(new)


def test_held_stamps_grow_strictly_even_when_the_clock_has_not_ticked():
    s = HeldStamps()
    a = s.next(10.0)
    b = s.next(10.0)                 # same sim tick: just above
    c = s.next(10.0)
    assert a == 10.0 and b > a and c > b and c - a < 1e-5
    assert s.next(10.5) == 10.5      # the clock moved on: the clock's time
    assert s.next(10.2) > 10.5       # never back (a message stamped earlier is an older one)
