"""Campaigns: the scenario `sweep` generator, the envelope (summary, table, figure), the
envelope.yaml scenario and mean_time_to_lift in the summary. No ROS, no Ray."""
import json
import math
import os

import pytest

from vs_grasping.bench.report import envelope_lines, summary_markdown, write_envelope_figure
from vs_grasping.bench.result_store import ResultStore
from vs_grasping.bench.scenario import SCENARIO_DIR, load_scenario
from vs_grasping.bench.scoring import make_result
from scenario_cases import ORIGIN, error_of, parse

PLACEMENTS = [{"object": "water_bottle", "position": [-0.125, 0.0]},
              {"object": "orange", "position": [0.125, 0.20]}]


def sweep_group(name, **sweep):
    return {"name": name, "sweep": sweep, "trials": PLACEMENTS}


def test_a_sweep_makes_one_group_per_mode_and_magnitude():
    sc = parse({"arm_mount_error": "0.01 0 0 0 0 0", "groups": [
        sweep_group("left", parameter="arm_mount_error", direction="left",
                    magnitudes=[0.0, 0.04, 0.08], visual_feedback=[True, False]),
        {"name": "plain", "trials": PLACEMENTS[:1]}]})
    assert sc.groups == ["left/servo/0cm", "left/servo/4cm", "left/servo/8cm",
                         "left/open_loop/0cm", "left/open_loop/4cm", "left/open_loop/8cm",
                         "plain"]
    assert len(sc.trials) == 6 * 2 + 1
    by_group = {t.group: t for t in sc.trials}
    # the block's own error plus magnitude x direction, the mode from the sweep
    assert by_group["left/servo/8cm"].stack.arm_mount_error == (0.01, 0.08, 0, 0, 0, 0)
    assert by_group["left/open_loop/4cm"].stack.arm_mount_error == (0.01, 0.04, 0, 0, 0, 0)
    assert not by_group["left/open_loop/4cm"].stack.visual_feedback
    assert by_group["left/servo/4cm"].stack.visual_feedback
    assert by_group["plain"].stack.arm_mount_error == (0.01, 0, 0, 0, 0, 0)
    p = sc.sweep_points["left/open_loop/8cm"]
    assert (p.sweep, p.parameter, p.direction, p.magnitude, p.unit, p.mode) == \
        ("left", "arm_mount_error", "left", 0.08, "cm", "open_loop")
    assert p.zero_stack == by_group["left/open_loop/0cm"].stack
    assert "plain" not in sc.sweep_points
    # each point's trials are the block's placements, seeds by index as everywhere
    assert [t.object for t in sc.trials[:4]] == ["water_bottle", "orange"] * 2
    assert len({t.seed for t in sc.trials}) == len(sc.trials)


def test_sweep_directions_units_and_the_camera():
    sc = parse({"groups": [
        sweep_group("yaw", parameter="arm_mount_error", direction="yaw",
                    magnitudes=[math.radians(5)]),
        sweep_group("tilt", parameter="camera_mount_error", direction="pitch",
                    magnitudes=[math.radians(1.5)], visual_feedback=False),
        sweep_group("diag", parameter="arm_mount_error", direction=[1, 1, 0, 0, 0, 0],
                    magnitudes=[0.01], unit="mm")]})
    assert sc.groups == ["yaw/servo/5deg", "tilt/open_loop/1.5deg", "diag/servo/10mm"]
    t = {t.group: t for t in sc.trials}
    assert t["yaw/servo/5deg"].stack.arm_mount_error[5] == pytest.approx(math.radians(5))
    assert t["tilt/open_loop/1.5deg"].stack.camera_mount_error[4] == \
        pytest.approx(math.radians(1.5))
    assert t["tilt/open_loop/1.5deg"].stack.arm_mount_error == (0.0,) * 6
    assert t["diag/servo/10mm"].stack.arm_mount_error[:2] == (0.01, 0.01)
    assert sc.sweep_points["diag/servo/10mm"].direction == "1 1 0 0 0 0"


def test_a_top_level_sweep_without_groups():
    sc = parse({"name": "solo", "sweep": {"parameter": "arm_mount_error", "direction": "up",
                                          "magnitudes": [0.02, 0.06]}, "trials": PLACEMENTS})
    assert sc.groups == ["solo/servo/2cm", "solo/servo/6cm"]


@pytest.mark.parametrize("sweep, expected", [
    ({"direction": "left", "magnitudes": [0.1]}, "groups[0].sweep.parameter: missing"),
    ({"parameter": "servo_gain", "direction": "left", "magnitudes": [0.1]},
     "groups[0].sweep.parameter: 'servo_gain' is not one of arm_mount_error, camera_mount_error"),
    ({"parameter": "arm_mount_error", "direction": "sideways", "magnitudes": [0.1]},
     "groups[0].sweep.direction: unknown direction 'sideways'"),
    ({"parameter": "arm_mount_error", "direction": [0, 0, 0, 0, 0, 0], "magnitudes": [0.1]},
     "groups[0].sweep.direction: the step is all zeros"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": []},
     "groups[0].sweep.magnitudes: expected a list of 1 to 50 numbers"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [-0.1]},
     "groups[0].sweep.magnitudes[0]: -0.1 is below the minimum 0"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.6]},
     "groups[0].sweep.magnitudes[0]: 0.6 is above the maximum 0.5"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1, 0.1]},
     "groups[0].sweep.magnitudes: a magnitude is given twice"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1], "unit": "deg"},
     "groups[0].sweep.unit: 'deg' does not suit a translational direction"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1], "unit": "in"},
     "groups[0].sweep.unit: 'in' is not one of m, cm, mm, rad, deg"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1],
      "visual_feedback": [True, "no"]}, "groups[0].sweep.visual_feedback[1]: expected true or"),
    ({"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1], "steps": 3},
     "groups[0].sweep.steps: unknown field 'steps'"),
])
def test_bad_sweeps_are_refused_naming_the_field(sweep, expected):
    assert expected in error_of({"groups": [{"name": "g", "sweep": sweep,
                                             "trials": PLACEMENTS}]})


def test_sweep_group_names_must_not_clash():
    sweep = {"parameter": "arm_mount_error", "direction": "left", "magnitudes": [0.1]}
    assert "made twice" in error_of({"groups": [
        {"name": "a", "sweep": sweep, "trials": PLACEMENTS},
        {"name": "a/servo/10cm", "trials": PLACEMENTS}]})
    assert "not both" in error_of({"sweep": sweep, "groups": [{"trials": PLACEMENTS}]})


def test_the_envelope_scenario_covers_the_issue():
    sc = load_scenario(os.path.join(SCENARIO_DIR, "envelope.yaml"), ORIGIN)
    pts = sc.sweep_points
    assert len(sc.trials) == 102 and len(pts) == 34
    assert len({t.stack for t in sc.trials}) == 34
    for g in sc.groups:                       # at least 3 placements at every point
        assert sum(1 for t in sc.trials if t.group == g) >= 3
    lines = {(p.sweep, p.mode) for p in pts.values()}
    assert len(lines) == 12                   # 6 sweeps x 2 modes
    cm = lambda s: sorted(round(p.magnitude * 100, 3) for p in pts.values()
                          if p.sweep == s and p.visual_feedback)
    assert cm("arm_left") == [0, 4, 8, 12]
    for s in ("arm_right", "arm_forward", "arm_up"):
        assert cm(s) == [4, 8, 12]
    deg = lambda s: sorted(round(math.degrees(p.magnitude), 2) for p in pts.values()
                           if p.sweep == s and not p.visual_feedback)
    assert deg("arm_yaw") == [5, 10] and deg("camera_tilt") == [1.5, 3]
    # directions: left +y, right -y, forward +x, up +z of base_link
    t = {x.group: x for x in sc.trials}
    assert t["arm_right/servo/8cm"].stack.arm_mount_error == (0, -0.08, 0, 0, 0, 0)
    assert t["arm_forward/open_loop/12cm"].stack.arm_mount_error == (0.12, 0, 0, 0, 0, 0)
    assert t["arm_up/servo/4cm"].stack.arm_mount_error == (0, 0, 0.04, 0, 0, 0)
    assert t["camera_tilt/servo/3deg"].stack.camera_mount_error[4] == \
        pytest.approx(math.radians(3), abs=1e-6)
    # the other sweeps' 0 is arm_left's, the same stack
    zero = t["arm_left/servo/0cm"].stack
    assert all(p.zero_stack == zero for p in pts.values() if p.visual_feedback)


def _raw(success, time_to_lift=None):
    return {"worker": "w0", "abort": None, "lift_height": 0.06 if success else 0.0,
            "time_to_lift": time_to_lift,
            "grasp": {"success": success, "code": 0 if success else -8,
                      "code_name": "SUCCESS" if success else "GRASP_FAILED", "message": "",
                      "final_error": 0.004, "duration": 20.0, "servo_time": 3.0,
                      "recoveries": 0, "recovery_log": []},
            "sim_time": 21.0, "wall_time": 30.0}


def _campaign():
    return parse({"groups": [
        sweep_group("left", parameter="arm_mount_error", direction="left",
                    magnitudes=[0.0, 0.08], visual_feedback=[True, False]),
        sweep_group("right", parameter="arm_mount_error", direction="right",
                    magnitudes=[0.08], visual_feedback=[True, False]),
        sweep_group("tilt", parameter="camera_mount_error", direction="pitch",
                    magnitudes=[0.05236])]})


def _results(sc, outcome):
    return [make_result(t, _raw(outcome(t), 12.0 if outcome(t) else None)) for t in sc.trials]


def test_envelope_lines_rates_intervals_and_the_shared_zero():
    sc = _campaign()
    # open loop fails at 8 cm; servo fails one of two at 8 cm right
    fail = {("left/open_loop/8cm", "water_bottle"), ("left/open_loop/8cm", "orange"),
            ("right/open_loop/8cm", "water_bottle"), ("right/open_loop/8cm", "orange"),
            ("right/servo/8cm", "orange")}
    results = _results(sc, lambda t: (t.group, t.object) not in fail)
    lines = envelope_lines(sc.sweep_points, results)
    assert [(ln["sweep"], ln["mode"]) for ln in lines] == [
        ("left", "servo"), ("left", "open_loop"), ("right", "servo"), ("right", "open_loop"),
        ("tilt", "servo")]
    right_servo = lines[2]
    assert [(p["value"], p["successes"], p["n"], p["shared"]) for p in right_servo["points"]] \
        == [(0.0, 2, 2, True), (8.0, 1, 2, False)]
    assert right_servo["points"][0]["group"] == "left/servo/0cm"
    assert right_servo["points"][1]["ci95_low"] == pytest.approx(0.0945, abs=1e-3)
    assert right_servo["points"][1]["ci95_high"] == pytest.approx(0.9055, abs=1e-3)
    assert [(p["value"], p["success_rate"]) for p in lines[3]["points"]] == [(0, 1.0), (8, 0.0)]
    tilt = lines[4]
    assert tilt["unit"] == "deg" and [p["value"] for p in tilt["points"]] == [0.0, 3.0]
    assert tilt["points"][0]["shared"]          # the no-error stack, from the left sweep
    # a point with no finished trial is left out (a subset run), and a line with only the
    # shared 0; a trial the harness aborted is reported, not counted
    partial = [r for r in results if r["group"] != "right/servo/8cm"]
    aborted = make_result(next(t for t in sc.trials if t.group == "left/servo/8cm"),
                          {"abort": "the grasp stack exited (code 1) while starting",
                           "worker": "w0"})
    partial = [aborted if r["index"] == aborted["index"] else r for r in partial]
    lines = envelope_lines(sc.sweep_points, partial)
    assert [(ln["sweep"], ln["mode"]) for ln in lines] == [
        ("left", "servo"), ("left", "open_loop"), ("right", "open_loop"), ("tilt", "servo")]
    assert [(p["value"], p["n"], p["aborted"]) for p in lines[0]["points"]] == \
        [(0.0, 2, 0), (8.0, 1, 1)]


def test_the_store_writes_the_envelope_figure_table_and_mean_time_to_lift(tmp_path):
    sc = _campaign()
    store = ResultStore(str(tmp_path), sc)
    results = _results(sc, lambda t: not (t.group.endswith("open_loop/8cm")))
    for r in results:
        store.record(r, write_outputs=False)
    doc = store.write_outputs(run_info={"wall_time_s": 10.0, "workers": 1})
    s = doc["summary"]
    assert s["mean_time_to_lift"] == pytest.approx(12.0)
    assert s["by_group"]["left/open_loop/8cm"]["mean_time_to_lift"] is None
    assert s["by_group"]["left/servo/8cm"]["mean_time_to_lift"] == pytest.approx(12.0)
    assert len(s["envelope"]) == 5
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["summary"]["envelope"] == s["envelope"]
    png = (tmp_path / "envelope.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000
    md = (tmp_path / "summary.md").read_text()
    assert "## Envelope" in md and "| left (arm_mount_error left) | open_loop | " in md
    assert "100.0% (2/2) [34-100%]* |" in md           # right's shared 0
    assert "| mean time to lift (sim, s; trials that lifted) | 12.0 |" in md
    assert "## Groups" in md and "## Group `" not in md   # a campaign: a row per group


def test_mean_time_to_lift_is_null_when_nothing_lifted(tmp_path):
    sc = parse({"trials": PLACEMENTS})
    store = ResultStore(str(tmp_path), sc)
    for t in sc.trials:
        store.record(make_result(t, _raw(False)), write_outputs=False)
    doc = store.write_outputs()
    assert doc["summary"]["mean_time_to_lift"] is None
    assert "envelope" not in doc["summary"] and not (tmp_path / "envelope.png").exists()
    md = summary_markdown("t", doc["summary"], {})
    assert "| mean time to lift (sim, s; trials that lifted) | n/a |" in md


def test_envelope_figure_of_one_unit(tmp_path):
    sc = parse({"groups": [sweep_group("up", parameter="arm_mount_error", direction="up",
                                       magnitudes=[0.0, 0.05])]})
    lines = envelope_lines(sc.sweep_points, _results(sc, lambda t: t.object == "orange"))
    path = write_envelope_figure(lines, str(tmp_path / "e.png"))
    assert open(path, "rb").read(4) == b"\x89PNG"
