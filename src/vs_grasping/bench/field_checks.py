"""Checks of single scenario YAML values: each returns the value normalised or raises ValueError
naming the field's path (e.g. ``trials[3].position: expected [x, y] in m ...``)."""
import math


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_number(v, path, low=None, high=None, integer=False):
    if integer:
        if not isinstance(v, int) or isinstance(v, bool):
            raise ValueError("%s: expected an integer, got %r" % (path, v))
    elif not is_number(v):
        raise ValueError("%s: expected a finite number, got %r" % (path, v))
    if low is not None and v < low:
        raise ValueError("%s: %r is below the minimum %r" % (path, v, low))
    if high is not None and v > high:
        raise ValueError("%s: %r is above the maximum %r" % (path, v, high))
    return int(v) if integer else float(v)


def check_bool(v, path):
    if not isinstance(v, bool):
        raise ValueError("%s: expected true or false, got %r" % (path, v))
    return v


def check_pose6(v, path):
    """'x y z roll pitch yaw' string or list of 6 numbers -> tuple of 6 floats (m, rad)."""
    if isinstance(v, str):
        parts = v.split()
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError("%s: expected 'x y z roll pitch yaw' (m, rad), got %r" % (path, v))
    elif isinstance(v, (list, tuple)):
        values = list(v)
    else:
        raise ValueError("%s: expected 'x y z roll pitch yaw' (m, rad), got %r" % (path, v))
    if len(values) != 6 or not all(is_number(x) for x in values):
        raise ValueError("%s: expected 6 finite numbers (x y z roll pitch yaw, m and rad), got %r"
                         % (path, v))
    return tuple(float(x) for x in values)


def check_fields(d, allowed, path):
    """`d` is a mapping with no keys outside `allowed` ("" path = the scenario's top level)."""
    if not isinstance(d, dict):
        raise ValueError("%s: expected a mapping, got %r" % (path or "scenario", d))
    for k in d:
        if k not in allowed:
            raise ValueError("%s: unknown field %r (allowed: %s)"
                             % ((path + "." if path else "") + str(k), k, ", ".join(allowed)))


def check_position(v, path):
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(is_number(x) for x in v)):
        raise ValueError("%s: expected [x, y] in m (table grid frame), got %r" % (path, v))
    return (float(v[0]), float(v[1]))


def check_yaw(v, path):
    if v == "random":
        return v
    if not is_number(v):
        raise ValueError("%s: expected a number (rad) or 'random', got %r" % (path, v))
    return float(v)
