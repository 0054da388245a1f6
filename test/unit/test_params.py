"""params.fill_dataclass: the one parameter reader (unknown and mistyped keys refused by name)."""
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import pytest

from vs_grasping.params import fill_dataclass


@dataclass
class Inner:
    radius: float = 0.1      # m
    count: int = 3

    def validate(self):
        if self.radius <= 0:
            raise ValueError("inner.radius must be > 0 m")
        return self


@dataclass
class Outer:
    name: str = "x"
    enabled: bool = True
    gain: float = 1.0
    pans: Sequence[float] = (0.0, 0.5)
    tags: List[int] = field(default_factory=lambda: [0, 1])
    pair: Tuple[float, float] = (0.0, 0.0)
    half_depth: Dict[str, float] = field(default_factory=dict)
    optional: Optional[float] = None
    inner: Inner = field(default_factory=Inner)


def test_defaults_and_conversions():
    o = fill_dataclass(Outer, {"gain": 2, "pans": [0.1, -0.2], "inner": {"count": 5},
                               "half_depth": {"cup": 0.04}, "optional": 3})
    assert o.gain == 2.0 and isinstance(o.gain, float)
    assert o.pans == (0.1, -0.2) and o.tags == [0, 1] and o.name == "x"
    assert o.inner == Inner(0.1, 5) and o.half_depth == {"cup": 0.04} and o.optional == 3.0
    assert fill_dataclass(Outer, None) == Outer()


@pytest.mark.parametrize("values, message", [
    ({"gian": 1.0}, "unknown parameter(s) node.gian"),
    ({"inner": {"radus": 1.0}}, "node.inner.radus"),
    ({"gain": "high"}, "node.gain: expected a number, got 'high'"),
    ({"enabled": 1}, "node.enabled: expected true or false"),
    ({"inner": {"count": 2.5}}, "node.inner.count: expected an integer"),
    ({"tags": [0, "a"]}, "node.tags[1]: expected an integer"),
    ({"pair": [1.0]}, "node.pair: expected 2 values"),
    ({"pans": 0.3}, "node.pans: expected a list"),
    ({"half_depth": {"cup": "deep"}}, "node.half_depth.cup: expected a number"),
    ({"inner": {"radius": -1.0}}, "inner.radius must be > 0 m"),     # the class's own validate()
    ({"inner": 3}, "node.inner: expected a mapping"),
])
def test_refused_by_name(values, message):
    with pytest.raises(ValueError) as e:
        fill_dataclass(Outer, values, "node")
    assert message in str(e.value)
