"""One way to read parameters: a nested dict (a YAML file, or a node's private ROS parameters)
-> a validated dataclass. ROS-free; `nodes.ros_io.read_params` feeds it rospy's dict.

Unknown keys and mistyped values are refused by their full name ("pregrasp.lift_step: expected
a number, got 'high'"), as servo_node does in C++, so a typo in a YAML file fails at start-up
instead of silently keeping a default.
"""
import dataclasses
import typing


def fill_dataclass(cls, values, section=""):
    """An instance of dataclass `cls` from the dict `values`, fields not given keep their
    defaults; nested dataclass fields take nested dicts. Calls `validate()` when the class has one
    (it may return the instance or None). Raises ValueError naming the offending key."""
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ValueError("%s: expected a mapping of parameters, got %r" % (section or cls.__name__, values))
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError("unknown parameter(s) %s (known: %s)" % (
            ", ".join(_join(section, k) for k in unknown), ", ".join(names)))
    kwargs = {k: _convert(hints.get(k, typing.Any), v, _join(section, k)) for k, v in values.items()}
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        obj = validate() or obj
    return obj


def _join(section, key):
    return "%s.%s" % (section, key) if section else str(key)


def _convert(hint, value, name):
    """`value` checked (and gently converted: int -> float, list -> tuple) against type `hint`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is typing.Any:
        return value
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _convert(arg, value, name)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError(errors[0])
    if dataclasses.is_dataclass(hint):
        return fill_dataclass(hint, value, name)
    if hint is bool:
        if not isinstance(value, bool):
            raise ValueError("%s: expected true or false, got %r" % (name, value))
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError("%s: expected an integer, got %r" % (name, value))
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError("%s: expected a number, got %r" % (name, value))
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ValueError("%s: expected a string, got %r" % (name, value))
        return value
    if origin in (list, tuple, typing.Sequence, _abc_sequence()) or hint in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ValueError("%s: expected a list, got %r" % (name, value))
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ValueError("%s: expected %d values, got %r" % (name, len(args), value))
            items = [_convert(a, v, "%s[%d]" % (name, i)) for i, (a, v) in enumerate(zip(args, value))]
        else:
            item = args[0] if args else typing.Any
            items = [_convert(item, v, "%s[%d]" % (name, i)) for i, v in enumerate(value)]
        return list(items) if origin is list or hint is list else tuple(items)
    if origin in (dict, typing.Mapping, _abc_mapping()) or hint is dict:
        if not isinstance(value, dict):
            raise ValueError("%s: expected a mapping, got %r" % (name, value))
        kt, vt = args if args else (typing.Any, typing.Any)
        return {_convert(kt, k, name): _convert(vt, v, _join(name, k)) for k, v in value.items()}
    return value


def _abc_sequence():
    import collections.abc
    return collections.abc.Sequence


def _abc_mapping():
    import collections.abc
    return collections.abc.Mapping
