"""vs_grasping.diagnostics: the level rules behind every node's /diagnostics (no ROS)."""
import math

import pytest

from vs_grasping import diagnostics as d
from vs_grasping.params import fill_dataclass


def test_limits_levels_at_the_boundaries():
    lim = d.Limits(0.5, 1.0).validate()
    assert lim.level(0.0) == d.OK
    assert lim.level(0.499) == d.OK
    assert lim.level(0.5) == d.WARN
    assert lim.level(0.999) == d.WARN
    assert lim.level(1.0) == d.ERROR
    assert lim.level(None) == d.ERROR          # never received
    assert lim.level(math.nan) == d.ERROR


@pytest.mark.parametrize("warn, error", [(0.0, 1.0), (1.0, 0.5), (-1.0, 1.0), (0.5, math.inf)])
def test_limits_refuse_bad_values(warn, error):
    with pytest.raises(ValueError, match="warn"):
        d.Limits(warn, error).validate("x")


def test_params_validate_and_name_the_key():
    p = fill_dataclass(d.DiagnosticsParams, {"image_age_error": 2, "period": 0.25})
    assert p.image_age_error == 2.0 and p.limits("image_age") == d.Limits(0.5, 2.0)
    with pytest.raises(ValueError, match="image_age"):
        fill_dataclass(d.DiagnosticsParams, {"image_age_warn": 3.0})     # > error 1.0
    with pytest.raises(ValueError, match="period"):
        fill_dataclass(d.DiagnosticsParams, {"period": 0.0})
    with pytest.raises(ValueError, match="unknown"):
        fill_dataclass(d.DiagnosticsParams, {"image_age": 1.0})


def test_input_monitor_age_rate_and_levels():
    m = d.InputMonitor("rgb", d.Limits(0.5, 1.0))
    r = m.report(10.0)
    assert r.level == d.ERROR and "none received" in r.message
    for i in range(16):                                  # 15 Hz for 1 s
        m.tick(10.0 + i / 15.0)
    now = 11.0
    assert m.age(now) == pytest.approx(0.0)
    assert m.rate(now) == pytest.approx(15.0)
    r = m.report(now)
    assert r.level == d.OK and "15.0 Hz" in r.message
    assert r.values["rgb age (s)"] == "0.000"
    assert m.report(11.6).level == d.WARN               # camera stopped 0.6 s ago
    r = m.report(12.2)
    assert r.level == d.ERROR and "none for 1.20 s" in r.message
    assert m.rate(14.0) == 0.0                           # nothing in the window
    assert m.age(9.0) == 0.0                             # clock jumped back (sim reset)


def test_clock_watch_reports_a_stopped_clock():
    c = d.ClockWatch(stall=3.0)
    assert c.report(5.0, 100.0).level == d.OK
    assert c.report(5.0, 102.9).level == d.OK
    r = c.report(5.0, 103.0)
    assert r.level == d.ERROR and "clock" in r.message
    assert c.report(5.1, 104.0).level == d.OK            # moving again


def test_latency_and_code_reports():
    lim = d.Limits(0.3, 1.0)
    assert d.latency_report("detector", None, lim).level == d.OK
    assert d.latency_report("detector", 0.05, lim).level == d.OK
    r = d.latency_report("detector", 0.4, lim)
    assert r.level == d.WARN and "slow" in r.message
    assert d.latency_report("detector", 1.5, lim).level == d.ERROR
    kw = dict(warn_codes=(-1,), error_codes=(-2,))
    assert d.code_report("tracker", None, "", "", **kw).level == d.OK
    assert d.code_report("tracker", 0, "OK", "", **kw).level == d.OK
    assert d.code_report("tracker", 1, "NOT_SEEN", "", **kw).level == d.OK
    assert d.code_report("tracker", -1, "REJECTED", "ambiguous", **kw).level == d.WARN
    r = d.code_report("tracker", -2, "INVALID_INPUT", "no camera image", **kw)
    assert r.level == d.ERROR and "INVALID_INPUT: no camera image" in r.message
    assert r.values == {"tracker": "INVALID_INPUT (-2)"}


def test_merge_keeps_the_worst():
    ok, warn, err = (d.Report(d.OK, "a", {"a": "1"}), d.Report(d.WARN, "b", {"b": "2"}),
                     d.Report(d.ERROR, "c", {"c": "3"}))
    m = d.merge([ok, warn, err])
    assert m.level == d.ERROR and m.message == "c" and m.values == {"a": "1", "b": "2", "c": "3"}
    assert d.merge([ok, d.Report(d.OK, "z")]).message == "a; z"
    assert d.merge([]).level == d.OK
    assert d.level_name(d.WARN) == "WARN"


def test_calibration_report_warns_from_the_threshold():
    assert d.calibration_report(float("nan"), 0.02).level == d.OK
    ok = d.calibration_report(0.004, 0.02)
    assert ok.level == d.OK and "4.0 mm" in ok.message
    drifted = d.calibration_report(0.08, 0.02)
    assert drifted.level == d.WARN and "drifted" in drifted.message
