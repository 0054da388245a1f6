"""Shared by the bench tests: a scenario parsed at the default table's grid origin, and the
ValueError message a bad one raises."""
import pytest

from vs_grasping.bench.scenario import parse_scenario

ORIGIN = (0.50, -0.10)          # m, base_link xy of the grid origin (SimConfig.grid_origin)


def parse(data):
    return parse_scenario(data, "test", origin=ORIGIN)


def error_of(data):
    with pytest.raises(ValueError) as e:
        parse(data)
    return str(e.value)
