"""Benchmark core and runner without a ROS master (vs_grasping.bench: scenario, scoring, report,
result_store, benchmark_runner, the ROS-free part of benchmark_worker).

The runner tests replace the ROS worker by this file run as a fake worker (`--fake-worker`):
same JSON-lines protocol, synthetic measurements derived from the trial seed, so parallel and
serial runs, resume and a dying worker can be checked in seconds.
"""
import glob
import hashlib
import argparse
import copy
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from vs_grasping.bench.benchmark_worker import (GroundTruth, ServiceFailure, Worker,
                                               stop_process_group)
from vs_grasping.bench.report import summary_markdown, write_heatmap
from vs_grasping.bench.result_store import ResultStore
from vs_grasping.bench.scenario import (MIN_GAP, SCENARIO_DIR, footprint_radius, load_scenario,
                                        resolve_scenario, robot_distance,
                                        table_limits, table_spec, trial_seed)
from vs_grasping.bench.scoring import (ABORTED, ERL_LIFT, RESULT_KEYS, center_height,
                                       center_point, distractor_motion,
                                       ground_truth_measurements,
                                       ground_truth_sample, is_lifted, lift_height, make_result,
                                       summarize, wilson_interval)
from vs_grasping import PACKAGE_ROOT
from vs_grasping.bench.trial import Trial
from vs_grasping.sim.objects import BENCHMARK_OBJECTS, EVALUATION_ONLY, OBJECTS
from scenario_cases import ORIGIN, error_of, parse

SCENARIOS = os.path.join(PACKAGE_ROOT, "config", "scenarios")

GRID = {"objects": ["water_bottle", "tall_mug", "coffee_cup", "espresso_cup", "orange"],
        "x": [-0.125, 0.0, 0.125], "y": [0.0, 0.10, 0.20]}


def fake_raw(trial, worker="w0"):
    """Synthetic worker measurements: lift and outcome from the trial seed."""
    lifted = trial.seed % 4 != 0
    return {"worker": worker, "abort": None, "lift_height": 0.06 if lifted else 0.004,
            "grasp": {"success": lifted, "code": 0 if lifted else -8,
                      "code_name": "SUCCESS" if lifted else "GRASP_FAILED", "message": "fake",
                      "final_error": 0.001 * (trial.seed % 7), "duration": 20.0 + trial.seed % 5,
                      "servo_time": 3.0, "recoveries": trial.seed % 2, "recovery_log": []},
            "sim_time": 21.0, "wall_time": 0.01, "log": "", "plot": ""}


# ------------------------------------------------------------------------------ validation
def test_shipped_scenarios_load_with_the_planned_trials():
    erl = load_scenario(os.path.join(SCENARIOS, "erl_grasping.yaml"), ORIGIN)
    assert len(erl.trials) == 45
    assert {t.position for t in erl.trials} == {(x, y) for x in GRID["x"] for y in GRID["y"]}
    assert [t.object for t in erl.trials[::9]] == GRID["objects"]
    tol = load_scenario(os.path.join(SCENARIOS, "tolerance_8cm.yaml"), ORIGIN)
    assert tol.groups == ["open_loop", "visual_servo", "grid"]
    assert len(tol.trials) == 3 + 3 + 45
    assert all(t.stack.arm_mount_error == (0.0, -0.08, 0.0, 0.0, 0.0, 0.0) for t in tol.trials)
    assert [t.stack.visual_feedback for t in tol.trials[:6]] == [False] * 3 + [True] * 3
    assert [t.object for t in tol.trials[:3]] == ["water_bottle", "tall_mug", "orange"]
    assert len({t.stack for t in tol.trials}) == 2          # two stacks for the whole scenario
    smoke = load_scenario(os.path.join(SCENARIOS, "smoke.yaml"), ORIGIN)
    assert len(smoke.trials) == 3 and len({t.stack for t in smoke.trials}) == 1


@pytest.mark.parametrize("data, expected", [
    ({"trials": [{"object": "water_bottle", "position": [0, 0.1]},
                 {"object": "mug", "position": [0, 0.1]}]},
     "trials[1].object: unknown object 'mug' (known: water_bottle, tall_mug"),
    ({"trials": [{"object": "orange", "class": "cup", "position": [0, 0.1]}]},
     "trials[0].class: 'cup' does not match object 'orange' (class 'orange')"),
    ({"trials": [{"object": "orange", "position": [0, 0.9]}]},
     "trials[0].position: (0.000, 0.900) m is off the table"),
    ({"trials": [{"object": "orange", "position": [0.7, 0.1]}]},
     "trials[0].position: (0.700, 0.100) m is off the table"),
    ({"trials": [{"object": "orange", "positon": [0, 0.1]}]},
     "trials[0].positon: unknown field 'positon'"),
    ({"trials": [{"object": "orange", "position": [0, "near"]}]},
     "trials[0].position: expected [x, y] in m"),
    ({"trials": [{"object": "orange", "position": [0, 0.1], "visual_feedback": "yes"}]},
     "trials[0].visual_feedback: expected true or false"),
    ({"trials": [{"object": "orange", "position": [0, 0.1], "arm_mount_error": "0 -0.08"}]},
     "trials[0].arm_mount_error: expected 6 finite numbers"),
    ({"repetitions": 1.5, "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "repetitions: expected an integer"),
    ({"sucess_lift": 0.02, "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "sucess_lift: unknown field 'sucess_lift'"),
    ({"table_height": 0.54, "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "table_height: 0.54 is below the minimum 0.55"),
    ({"groups": [{"table_height": 0.91, "trials": [{"object": "orange", "position": [0, 0.1]}]}]},
     "groups[0].table_height: 0.91 is above the maximum 0.9"),
    ({"trials": [{"object": "orange", "position": [0, 0.1], "table_size": [0.5, 0.8]}]},
     "trials[0].table_size[0] (width): 0.5 is below the minimum 0.6"),
    ({"table_size": [1.2], "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "table_size: expected [width, depth] in m"),
    ({"trials": [{"object": "orange", "position": [0, 0.5], "table_size": [1.2, 0.6]}]},
     "trials[0].position: (0.000, 0.500) m is off the table"),
    ({"trials": [{"object": "orange", "position": "anywhere"}]},
     "trials[0].position: expected [x, y] in m"),
    ({"region": {"x": [0.2, -0.2]}, "trials": [{"object": "orange", "position": "random"}]},
     "region.x: min 0.200 > max -0.200 m"),
    ({"distractors": {"count": 4.5}, "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "distractors.count: expected an integer"),
    ({"distractors": {"count": [0, 3], "objects": ["mug"]},
      "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "distractors.objects[0]: unknown object 'mug'"),
    ({"random": {"objects": ["orange"]}}, "random.per_object: missing (required)"),
    ({"grid": dict(GRID, objects=["water_bottle", "cup"])},
     "grid.objects[1]: unknown object 'cup'"),
    ({"grid": dict(GRID, z=[0.0])}, "grid.z: unknown field 'z'"),
    ({"grid": GRID, "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "scenario: give exactly one of 'trials', 'grid' or 'random'"),
    ({"groups": [{"name": "a", "grid": GRID}, {"name": "b", "visual_feedbak": False,
                                                "grid": GRID}]},
     "groups[1].visual_feedbak: unknown field"),
    ({"groups": [{"name": "a", "trials": [{"object": "orange", "position": [0, 0.1],
                                           "yaw": "north"}]}]},
     "groups[0].trials[0].yaw: expected a number (rad) or 'random'"),
    ({"distractors": [{"object": "orange", "position": [0.0, 0.12]}],
      "trials": [{"object": "water_bottle", "position": [0, 0.1]}]},
     "trials[0].distractors[0].position: orange overlaps the target"),
    ({"distractors": [{"object": "tall_mug", "position": [0.15, 0.0]}],
      "trials": [{"object": "coffee_cup", "position": [0, 0.2]}]},
     "trials[0].distractors[0].object: tall_mug has the target's class 'cup'"),
    ({"distractors": [{"object": "tall_mug", "position": [0.3, 2.0]}],
      "trials": [{"object": "orange", "position": [0, 0.1]}]},
     "distractors[0].position: (0.300, 2.000) m is off the table"),
])
def test_bad_scenarios_are_refused_naming_the_field(data, expected):
    assert expected in error_of(data)


def test_load_scenario_reports_bad_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("trials: [ {object: orange\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_scenario(str(p), ORIGIN)


def test_table_limits_match_the_simulator_spawn_rule():
    # water bottle: 6.5 cm wide -> 4.25 cm margin; table x 0.36..1.16 m, y -0.70..0.50 m (base)
    x0, x1, y0, y1 = table_limits("water_bottle", ORIGIN)
    assert (x0, x1) == pytest.approx((-0.6 + 0.0425, 0.6 - 0.0425))
    assert (y0, y1) == pytest.approx((0.36 + 0.0425 - 0.5, 1.16 - 0.0425 - 0.5))


def test_resolve_scenario_takes_a_path_or_a_built_in_name(tmp_path):
    assert resolve_scenario("smoke") == os.path.join(SCENARIO_DIR, "smoke.yaml")
    p = tmp_path / "mine.yaml"
    p.write_text("trials: []\n")
    assert resolve_scenario(str(p)) == str(p)
    with pytest.raises(ValueError, match="no such file .built-in: .*erl_grasping"):
        resolve_scenario("nonexistent")


# ------------------------------------------------------------------------------ expansion
def test_expansion_is_ordered_deterministic_and_seeds_depend_on_index():
    data = {"seed": 5, "repetitions": 2, "grid": GRID}
    a, b = parse(data), parse(copy.deepcopy(data))
    assert len(a.trials) == 90
    assert [t.to_dict() for t in a.trials] == [t.to_dict() for t in b.trials]
    assert [t.index for t in a.trials] == list(range(90))
    assert [t.repetition for t in a.trials[:4]] == [0, 1, 0, 1]
    assert len({t.seed for t in a.trials}) == 90
    assert a.trials[7].seed == trial_seed(5, 7)
    c = parse(dict(data, seed=6))
    assert [t.seed for t in c.trials] != [t.seed for t in a.trials]
    # positions: object-major, then near row first, x left to right... (x from -0.125)
    assert [t.position for t in a.trials[:6:2]] == [(-0.125, 0.0), (0.0, 0.0), (0.125, 0.0)]


def test_random_yaw_and_jitter_come_from_the_trial_seed():
    data = {"seed": 2, "yaw": "random", "position_jitter": 0.01,
            "trials": [{"object": "orange", "position": [0, 0.1]}] * 3}
    a, b = parse(data), parse(copy.deepcopy(data))
    assert [t.yaw for t in a.trials] == [t.yaw for t in b.trials]
    assert len({t.yaw for t in a.trials}) == 3
    assert all(-math.pi <= t.yaw < math.pi for t in a.trials)
    assert all(abs(t.position[0]) <= 0.01 and abs(t.position[1] - 0.1) <= 0.01
               for t in a.trials)


def test_overrides_inherit_scenario_then_group_then_trial():
    s = parse({"arm_mount_error": "0 -0.08 0 0 0 0", "visual_feedback": True,
               "groups": [{"name": "g", "visual_feedback": False, "trials": [
                   {"object": "orange", "position": [0, 0.1]},
                   {"object": "orange", "position": [0, 0.1], "visual_feedback": True,
                    "arm_mount_error": [0, 0, 0, 0, 0, 0], "class": "orange"}]}]})
    t0, t1 = s.trials
    assert (t0.stack.visual_feedback, t0.stack.arm_mount_error[1]) == (False, -0.08)
    assert (t1.stack.visual_feedback, t1.stack.arm_mount_error) == (True, (0.0,) * 6)
    assert t0.group == "g" and t0.class_name == "orange"
    assert "visual_feedback:=false" in t0.stack.launch_args()
    assert "arm_mount_error:=0 -0.08 0 0 0 0" in t0.stack.launch_args()


def test_trial_round_trips_through_json():
    t = parse({"distractors": [{"object": "orange", "position": [0.3, 0.3], "yaw": 0.5}],
               "trials": [{"object": "tall_mug", "position": [0, 0.1]}]}).trials[0]
    t2 = Trial.from_dict(json.loads(json.dumps(t.to_dict())))
    assert t2 == t and t2.key() == t.key()
    assert t.dirname == "000_tall_mug_0.000_0.100"


def test_calibrate_is_a_stack_field_that_keeps_old_keys():
    s = parse({"groups": [{"name": "cal", "calibrate": True, "trials": [
        {"object": "orange", "position": [0, 0.1]}]},
        {"name": "plain", "trials": [{"object": "orange", "position": [0, 0.1]}]}]})
    cal, plain = s.trials
    assert cal.stack.calibrate and not plain.stack.calibrate
    assert cal.stack != plain.stack              # a calibrated stack is not shared
    assert not any("calibrate" in a for a in cal.stack.launch_args())
    assert Trial.from_dict(json.loads(json.dumps(cal.to_dict()))) == cal
    # the fingerprint of an uncalibrated trial is what it was before the field existed
    d = plain.to_dict()
    d.pop("trial_timeout")
    d["stack"].pop("calibrate")
    d["stack"].pop("online_correction")
    d["stack"].pop("base_motion")
    assert plain.key() == hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    assert cal.key() != plain.key()
    with pytest.raises(ValueError, match="calibrate: expected true or false"):
        parse({"calibrate": "maybe", "trials": [{"object": "orange", "position": [0, 0.1]}]})


def test_online_correction_is_a_stack_field_off_only_when_asked():
    s = parse({"groups": [{"name": "off", "online_correction": False, "trials": [
        {"object": "orange", "position": [0, 0.1]}]},
        {"name": "on", "trials": [{"object": "orange", "position": [0, 0.1]}]}]})
    off, on = s.trials
    assert on.stack.online_correction and not off.stack.online_correction
    assert "online_correction:=false" in off.stack.launch_args()
    assert not any("online_correction" in a for a in on.stack.launch_args())
    assert off.key() != on.key() and Trial.from_dict(json.loads(json.dumps(off.to_dict()))) == off
    with pytest.raises(ValueError, match="online_correction: expected true or false"):
        parse({"online_correction": 3, "trials": [{"object": "orange", "position": [0, 0.1]}]})


def test_base_motion_is_a_stack_field_passed_to_the_launch_and_kept_out_of_old_keys():
    s = parse({"base_motion": False, "groups": [
        {"name": "fixed", "trials": [{"object": "orange", "position": [0, 0.1]}]},
        {"name": "mobile", "base_motion": True, "trials": [
            {"object": "orange", "position": [0, 0.1]},
            {"object": "orange", "position": [0, 0.2], "base_motion": False}]}]})
    fixed, mobile, trial_off = s.trials
    assert not fixed.stack.base_motion and mobile.stack.base_motion
    assert not trial_off.stack.base_motion
    assert "base_motion:=false" in fixed.stack.launch_args()
    assert "base_motion:=true" in mobile.stack.launch_args()
    assert fixed.stack != mobile.stack           # a fixed-base stack is not shared
    assert Trial.from_dict(json.loads(json.dumps(fixed.to_dict()))) == fixed
    # a default trial's fingerprint is what it was before the field existed
    d = mobile.to_dict()
    d.pop("trial_timeout")
    for k in ("calibrate", "online_correction", "base_motion"):
        d["stack"].pop(k)
    assert mobile.key() == hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]
    assert fixed.key() != parse({"trials": [{"object": "orange", "position": [0, 0.1]}]}
                                ).trials[0].key()
    # a record from before the field (no base_motion in its stack) reads as base motion on
    old = mobile.to_dict()
    old["stack"].pop("base_motion")
    assert Trial.from_dict(old).stack.base_motion
    with pytest.raises(ValueError, match="base_motion: expected true or false"):
        parse({"base_motion": "yes", "trials": [{"object": "orange", "position": [0, 0.1]}]})


def test_wide_table_scenarios_draw_the_same_trials_with_and_without_base_motion():
    wide = load_scenario(os.path.join(SCENARIOS, "wide_table.yaml"), ORIGIN)
    fixed = load_scenario(os.path.join(SCENARIOS, "wide_table_fixed_base.yaml"), ORIGIN)
    assert len(wide.trials) >= 30 and {t.object for t in wide.trials} == set(BENCHMARK_OBJECTS)
    assert all(t.stack.base_motion for t in wide.trials)
    assert not any(t.stack.base_motion for t in fixed.trials)
    assert [(t.object, t.position, t.yaw) for t in wide.trials] == \
        [(t.object, t.position, t.yaw) for t in fixed.trials]
    assert {t.table_size for t in wide.trials} == {(1.60, 0.80)}
    assert {t.table_height for t in wide.trials} == {0.74}
    xs = [t.position[0] for t in wide.trials]
    ys = [t.position[1] for t in wide.trials]
    # over the 1.0 x 0.5 m region in front of the start pose (base_link y 0 is grid x 0.10)
    assert min(xs) >= -0.40 and max(xs) <= 0.60 and max(xs) - min(xs) > 0.7
    assert min(ys) >= -0.10 and max(ys) <= 0.40 and max(ys) - min(ys) > 0.35
    # most outside the 25 x 20 cm grid reached from one standing point (erl_grasping's)
    outside = [t for t in wide.trials
               if not (-0.125 <= t.position[0] <= 0.125 and 0.0 <= t.position[1] <= 0.20)]
    assert len(outside) > len(wide.trials) / 2
    assert len({round(t.yaw, 3) for t in wide.trials}) == len(wide.trials)     # random yaw


def test_household_and_camera_error_scenarios_load():
    h = load_scenario(os.path.join(SCENARIOS, "household.yaml"), ORIGIN)
    assert len(h.trials) >= 60 and len({t.stack for t in h.trials}) == 1
    assert {t.table_height for t in h.trials} == {0.60, 0.74, 0.85}
    assert len({t.table_size for t in h.trials}) == 3
    assert {t.object for t in h.trials} == set(BENCHMARK_OBJECTS) | set(EVALUATION_ONLY)
    assert all(t.class_name == OBJECTS[t.object].class_name for t in h.trials)
    assert {len(t.distractors) for t in h.trials} == {0, 1, 2, 3}
    assert len({t.yaw for t in h.trials}) == len(h.trials)
    c = load_scenario(os.path.join(SCENARIOS, "camera_error.yaml"), ORIGIN)
    stacks = list(dict.fromkeys(t.stack for t in c.trials))
    assert [s.camera_mount_error for s in stacks] == [
        (0, 0, 0, 0, 0.05236, 0), (0, 0, 0, 0, 0, 0.05236), (0.02, 0, 0, 0, 0, 0),
        (0.02, 0, 0, 0, 0.05236, 0.05236)]
    assert [s.arm_mount_error[1] for s in stacks] == [0, 0, 0, -0.08]
    assert "camera_mount_error:=0 0 0 0 0.05236 0" in stacks[0].launch_args()


def test_table_height_and_size_at_every_level():
    trial = {"object": "orange", "position": [0, 0.1]}
    assert parse({"table_height": 0.55, "trials": [trial]}).trials[0].table_height == 0.55
    assert parse({"table_height": 0.90, "trials": [trial]}).trials[0].table_height == 0.90
    s = parse({"table_height": 0.6, "table_size": [1.0, 0.6], "groups": [
        {"name": "a", "trials": [trial, dict(trial, table_height=0.85, table_size=[2.0, 1.5])]},
        {"name": "b", "table_height": 0.7, "trials": [trial]}]})
    assert [(t.table_height, t.table_size) for t in s.trials] == [
        (0.6, (1.0, 0.6)), (0.85, (2.0, 1.5)), (0.7, (1.0, 0.6))]
    assert s.table_height == 0.6
    t = Trial.from_dict(json.loads(json.dumps(s.trials[1].to_dict())))
    assert t == s.trials[1]
    # a narrow table: positions are checked against the trial's own table
    assert "off the table" in error_of({"table_size": [0.6, 0.8], "trials": [
        {"object": "orange", "position": [0.3, 0.1]}]})


def test_random_yaw_and_positions_are_seeded_inside_the_region_and_apart():
    data = {"seed": 11, "yaw": "random", "table_size": [0.9, 0.7],
            "distractors": {"count": [0, 3]},
            "random": {"objects": list(OBJECTS), "per_object": 6}}
    a, b = parse(data), parse(copy.deepcopy(data))
    assert [t.to_dict() for t in a.trials] == [t.to_dict() for t in b.trials]
    assert [t.yaw for t in parse(dict(data, seed=12)).trials] != [t.yaw for t in a.trials]
    table = table_spec(0.74, (0.9, 0.7))
    counts = set()
    for t in a.trials:
        assert -math.pi <= t.yaw < math.pi
        placed = [(t.object, t.position)] + [(d.object, d.position) for d in t.distractors]
        counts.add(len(t.distractors))
        for oid, (x, y) in placed:
            x0, x1, y0, y1 = table_limits(oid, ORIGIN, table)
            assert -0.25 <= x <= 0.25 and 0.0 <= y <= 0.30
            assert x0 <= x <= x1 and y0 <= y <= y1
        for i in range(len(placed)):
            for j in range(i):
                (oi, pi), (oj, pj) = placed[i], placed[j]
                assert math.dist(pi, pj) >= footprint_radius(oi) + footprint_radius(oj) + MIN_GAP
        for d in t.distractors:                  # the target stays its class's nearest object
            if OBJECTS[d.object].class_name == t.class_name:
                assert robot_distance(d.position, ORIGIN) >= robot_distance(t.position,
                                                                            ORIGIN) + 0.05
    assert counts == {0, 1, 2, 3}
    region = parse({"region": {"x": [0.0, 0.1], "y": [0.2, 0.25]},
                    "trials": [{"object": "orange", "position": "random"}] * 5})
    assert all(0.0 <= t.position[0] <= 0.1 and 0.2 <= t.position[1] <= 0.25
               for t in region.trials)


def test_distractor_counts_pools_and_explicit_random_fields():
    base = {"trials": [{"object": "water_bottle", "position": [0, 0.1]}] * 4}
    two = parse(dict(base, distractors={"count": 2, "objects": ["orange", "water_bottle"]}))
    assert all(len(t.distractors) == 2 for t in two.trials)
    assert {d.object for t in two.trials for d in t.distractors} <= {"orange", "water_bottle"}
    assert all(not t.distractors for t in parse(dict(base, distractors={"count": 0})).trials)
    mixed = parse(dict(base, distractors=[
        {"object": "orange", "position": [0.2, 0.25], "yaw": "random"},
        {"object": "tall_mug", "position": "random"}])).trials
    assert all(t.distractors[0].position == (0.2, 0.25) for t in mixed)
    assert len({t.distractors[0].yaw for t in mixed}) == 4
    assert len({t.distractors[1].position for t in mixed}) == 4
    # same class as the target, farther from the robot: allowed
    far = parse(dict(base, distractors=[{"object": "small_bottle", "position": [0.0, 0.25]}]))
    assert far.trials[0].distractors[0].object == "small_bottle"


# ------------------------------------------------------------------------------ scoring
def test_lift_height_and_success_criteria():
    assert lift_height([0.80, 0.801, 0.84, 0.83, 0.80], 0.80) == pytest.approx(0.04)
    assert lift_height([0.79, float("nan"), 0.78], 0.80) == 0.0
    assert is_lifted(0.025, 0.02) and not is_lifted(0.025, ERL_LIFT)
    assert not is_lifted(0.02, 0.02)                    # "more than 2 cm"


def test_center_height_drops_when_the_object_tips_over():
    h = 0.21                                             # water bottle
    assert center_height((0, 0, 0.74), (0, 0, 0, 1), "water_bottle") == pytest.approx(
        0.74 + h / 2)
    s = math.sin(math.pi / 4)                            # lying on its side: axis horizontal
    assert center_height((0, 0, 0.74 + 0.0325), (s, 0, 0, s), "water_bottle") == \
        pytest.approx(0.74 + 0.0325)


def test_center_point_follows_the_object_axis():
    s = math.sin(math.pi / 4)                            # +90 deg about x: body z -> -y
    c = center_point((0.6, -0.1, 0.74), (s, 0, 0, s), "tall_mug")
    assert c == pytest.approx((0.6, -0.1 - 0.06, 0.74))


@pytest.mark.parametrize("k, n, lo, hi", [
    (8, 10, 0.4902, 0.9433), (37, 45, 0.6867, 0.9071), (0, 3, 0.0, 0.5615),
    (3, 3, 0.4385, 1.0), (5, 10, 0.2366, 0.7634), (1, 9, 0.0199, 0.4350)])
def test_wilson_interval_known_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_make_result_has_the_design_schema_and_decides_success_by_lift():
    t = parse({"trials": [{"object": "orange", "position": [0, 0.1]}]}).trials[0]
    raw = fake_raw(t)
    raw["grasp"].update(success=True, code=0, code_name="SUCCESS", final_error=float("nan"))
    raw["lift_height"] = 0.01                           # the manager claims success; it was not
    r = make_result(t, raw)
    assert set(RESULT_KEYS) <= set(r)
    assert (r["success"], r["reported_success"], r["final_error"]) == (False, True, None)
    ab = make_result(t, {"abort": "the grasp stack died", "worker": "w1"})
    assert (ab["success"], ab["code"], ab["code_name"]) == (False, ABORTED, "ABORTED")
    assert ab["message"] == "benchmark: the grasp stack died" and ab["aborted_by_benchmark"]


def test_a_disturbed_distractor_fails_the_benchmark_but_not_the_raw_rate():
    trial = parse({"distractors": [{"object": "orange", "position": [0.2, 0.25]},
                                   {"object": "tall_mug", "position": [-0.2, 0.25]}],
                   "trials": [{"object": "water_bottle", "position": [0, 0.1]},
                              {"object": "water_bottle", "position": [0, 0.1]}]}).trials
    upright, tipped = [0.8, 0.1, 0.74, 0, 0, 0, 1], [0.8, 0.1, 0.78, 0.5 ** 0.5, 0, 0, 0.5 ** 0.5]
    assert not distractor_motion(upright, [0.82, 0.1, 0.74, 0, 0, 0, 1])["disturbed"]
    assert distractor_motion(upright, [0.84, 0.1, 0.74, 0, 0, 0, 1])["moved_m"] == \
        pytest.approx(0.04)
    m = distractor_motion(upright, [0.8, 0.1, 0.74, 0, 0.2588, 0, 0.9659])   # tipped 30 deg
    assert m["tipped_deg"] == pytest.approx(30.0, abs=0.05)
    assert distractor_motion(upright, tipped)["disturbed"]
    names = ["water_bottle", "distractor0_orange", "distractor1_tall_mug"]
    ok = dict(fake_raw(trial[0])["grasp"], success=True, code=0, code_name="SUCCESS")
    raw = dict(fake_raw(trial[0]), grasp=ok, lift_height=0.06, object_names=names,
               distractors_initial=[upright, upright], distractors_final=[upright, tipped],
               object_lifts={names[0]: 0.06, names[1]: 0.0, names[2]: 0.0})
    r = make_result(trial[0], raw)
    assert r["success_raw"] and not r["success"] and r["grasped"] == "target"
    assert r["distractor_disturbed"] and r["disturbed_distractors"] == ["distractor1_tall_mug"]
    assert r["distractor_motion"][1]["tipped_deg"] == pytest.approx(90.0)
    # the wrong object lifted (and put back): a distractor grasped, the target not
    raw2 = dict(raw, grasp=dict(ok, success=False, code=-8, code_name="GRASP_FAILED"),
                lift_height=0.0, distractors_final=[upright, upright],
                object_lifts={names[0]: 0.0, names[1]: 0.05, names[2]: 0.0})
    r2 = make_result(trial[1], raw2)
    assert (r2["grasped"], r2["grasped_object"]) == ("distractor", "distractor0_orange")
    assert not r2["success_raw"] and r2["disturbed_distractors"] == ["distractor0_orange"]
    s = summarize([r, r2])
    assert (s["success_rate"], s["success_rate_raw"], s["n_distractor_disturbed"]) == (0, 0.5, 2)
    assert s["grasped"] == {"target": 1, "distractor": 1, "none": 0}
    assert s["by_table_height"]["0.740"]["n"] == 2
    assert [f["code_name"] for f in s["failures"]] == ["DISTRACTOR_DISTURBED", "GRASP_FAILED"]
    md = summary_markdown("t", s, {"workers": 1})
    assert "By table height:" in md and "| 0 | DISTRACTOR_DISTURBED | water_bottle |" in md
    assert "0.74, 1.20 x 0.80" in md and "a distractor disturbed in 2" in md


def test_ground_truth_samples_give_the_lift_and_the_closest_hand_distance():
    upright = (0.0, 0.0, 0.0, 1.0)
    hand_above = (0.6, -0.1, 0.74 + 0.105 + 0.05)       # 5 cm over the bottle's centre
    samples = [ground_truth_sample(10.0, (0.6, -0.1, 0.74), upright, hand_above, "water_bottle"),
               ground_truth_sample(12.0, (0.6, -0.1, 0.77), upright, (0.6, -0.1, 0.875),
                                   "water_bottle"),
               ground_truth_sample(13.0, (0.6, -0.1, 0.75), upright, hand_above, "water_bottle")]
    assert samples[0] == pytest.approx((10.0, 0.6, -0.1, 0.74, 0.845, 0.05))
    m = ground_truth_measurements(samples, sim_start=9.5)   # spawned 0.5 s before settling
    assert m["lift_height"] == pytest.approx(0.03)
    assert m["sim_time"] == pytest.approx(3.5)
    assert m["min_hand_object_distance"] == pytest.approx(0.0)
    assert (m["n_ground_truth_samples"], m["final_position"]) == (3, [0.6, -0.1, 0.75])
    # the first sample is the request: 2.0 s of sim time until it rose more than 2 cm
    assert m["time_to_lift"] == pytest.approx(2.0)
    assert ground_truth_measurements(samples, 9.5, lift_threshold=0.035)["time_to_lift"] is None


# ------------------------------------------------------------------------------ summary
def _grid_results(successes):
    """45 erl trials, `successes(trial)` -> bool."""
    out = []
    for t in parse({"grid": GRID}).trials:
        raw = fake_raw(t)
        ok = successes(t)
        raw["lift_height"] = 0.05 if ok else 0.0
        raw["grasp"].update(success=ok, code=0 if ok else -7,
                            code_name="SUCCESS" if ok else "KINEMATIC_LIMIT")
        out.append(make_result(t, raw))
    return out


def test_summary_tables_by_position_and_object():
    # the reference's result pattern: far row fails for espresso cup and orange, plus 2 more
    fail = lambda t: ((t.object in ("espresso_cup", "orange") and t.position[1] == 0.2)
                      or (t.object == "tall_mug" and t.position == (-0.125, 0.0))
                      or (t.object == "water_bottle" and t.position == (0.0, 0.0)))
    results = _grid_results(lambda t: not fail(t))
    s = summarize(results)
    assert (s["n_trials"], s["n_success"]) == (45, 37)
    assert s["success_rate"] == pytest.approx(37 / 45)
    assert s["success_rate_ci95"] == pytest.approx([0.6867, 0.9071], abs=1e-4)
    assert list(s["by_position"]) == ["%.3f,%.3f" % (x, y) for y in GRID["y"] for x in GRID["x"]]
    assert s["by_position"]["0.000,0.200"]["success_rate"] == pytest.approx(0.6)
    assert s["by_position"]["-0.125,0.000"]["successes"] == 4
    assert s["by_position"]["0.125,0.000"]["success_rate"] == 1.0
    assert s["by_object"]["espresso_cup"]["success_rate"] == pytest.approx(6 / 9)
    assert s["by_object"]["coffee_cup"]["class"] == "cup"
    assert s["failure_codes"] == {"KINEMATIC_LIMIT": 8}
    assert s["outcome_codes"] == {"SUCCESS": 37, "KINEMATIC_LIMIT": 8}
    md = summary_markdown("erl", s, {"wall_time_s": 100.0, "workers": 2,
                                     "real_time_factor": 0.9})
    assert "| y (m) \\ x (m) | -0.125 | 0.000 | 0.125 |" in md
    rows = [l for l in md.splitlines() if l.startswith("| 0.200 |")]
    assert rows and rows[0].count("60.0% (3/5)") == 3
    assert "| water_bottle | tall_mug | coffee_cup | espresso_cup | orange |" in md
    assert "66.7% (6/9)" in md and "82.2%" in md


def test_summary_groups_and_failure_codes():
    s = parse({"groups": [{"name": "open_loop", "visual_feedback": False,
                           "trials": [{"object": "orange", "position": [0, 0.1]}] * 2},
                          {"name": "vs", "trials": [{"object": "orange", "position": [0, 0.1]}]}]})
    results = []
    for t in s.trials:
        raw = fake_raw(t)
        ok = t.stack.visual_feedback
        raw["lift_height"] = 0.05 if ok else 0.0
        raw["grasp"].update(code=0 if ok else -8, code_name="SUCCESS" if ok else "GRASP_FAILED")
        results.append(make_result(t, raw))
    summ = summarize(results)
    assert summ["by_group"]["open_loop"]["success_rate"] == 0.0
    assert summ["by_group"]["vs"]["success_rate"] == 1.0
    assert summ["failure_codes"] == {"GRASP_FAILED": 2}
    assert "by_group" not in summ["by_group"]["vs"]
    md = summary_markdown("tol", summ, {})
    assert "## Group `open_loop`" in md and "| GRASP_FAILED | 2 |" in md


def test_heatmap_png_is_written(tmp_path):
    s = summarize(_grid_results(lambda t: t.position[1] < 0.2))
    path = write_heatmap(s, str(tmp_path / "heat.png"))
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(path) > 5000


# ------------------------------------------------------------------------------ store / resume
def test_store_writes_schema_and_resume_skips_finished_trials(tmp_path):
    scen = parse({"trials": [{"object": o, "position": [0, 0.1]} for o in
                             ("water_bottle", "tall_mug", "orange")]})
    store = ResultStore(str(tmp_path), scen)
    assert [t.index for t in store.pending()] == [0, 1, 2]
    for t in (scen.trials[2], scen.trials[0]):                  # finish out of order
        store.record(make_result(t, fake_raw(t)))
    doc = json.loads((tmp_path / "results.json").read_text())
    assert set(doc) >= {"scenario", "trials", "summary"}
    assert [r["index"] for r in doc["trials"]] == [0, 2]         # ordered by index
    for r in doc["trials"]:
        assert set(RESULT_KEYS) <= set(r)
        assert isinstance(r["success"], bool) and isinstance(r["code"], int)
        assert isinstance(r["position"], list) and len(r["position"]) == 2
    assert {"success_rate", "by_position", "by_object", "success_rate_3cm"} <= set(doc["summary"])
    assert (tmp_path / "summary.md").exists() and (tmp_path / "grid_heatmap.png").exists()
    assert not doc["complete"]

    # "interrupted" here; a trial line cut short by the kill is ignored and its trial redone
    with open(tmp_path / "trials.jsonl", "a") as f:
        f.write('{"index": 1, "key": "trunc')
    again = ResultStore(str(tmp_path), scen)
    assert [t.index for t in again.pending()] == [1]
    assert sorted(again.results) == [0, 2]
    # an edited scenario: trials whose definition changed are run again
    scen2 = parse({"trials": [{"object": o, "position": [0, 0.1]} for o in
                              ("water_bottle", "tall_mug", "coffee_cup")]})
    assert [t.index for t in ResultStore(str(tmp_path), scen2).pending()] == [1, 2]


def test_retry_aborted_reruns_only_harness_aborts(tmp_path):
    scen = parse({"trials": [{"object": "orange", "position": [0, 0.1]}] * 2})
    store = ResultStore(str(tmp_path), scen)
    store.record(make_result(scen.trials[0], {"abort": "stack died", "worker": "w0"}))
    store.record(make_result(scen.trials[1], fake_raw(scen.trials[1])))
    assert ResultStore(str(tmp_path), scen).pending() == []
    assert [t.index for t in ResultStore(str(tmp_path), scen, retry_aborted=True).pending()] \
        == [0]


# ------------------------------------------------------------------------------ worker
class FakeRos:
    """The worker's ROS side (nodes/benchmark_worker.RosLink) without ROS: sim time advances
    0.1 s per ground-truth read; the grasp lifts the object 5 cm and replies with a log file."""

    SERVICES = ()

    def __init__(self, log_path, fail=None):
        self.log_path, self.fail = log_path, fail
        self.t, self.lifted, self.spawned = 100.0, False, []

    def reset(self, table_height=0.0, table_width=0.0, table_depth=0.0):
        if self.fail:
            raise self.fail
        self.table = (table_height, table_width, table_depth)
        return 0, ""

    def spawn(self, object_id, name, x, y, yaw):
        self.spawned.append((object_id, name))
        return 0, ""

    def ground_truth_reader(self):
        def read(names):
            self.t += 0.1
            z = 0.74 + (0.05 if self.lifted else 0.0)
            out = [GroundTruth(0, "", self.t, (0.6, -0.1, z), (0, 0, 0, 1), (0.6, -0.1, z + 0.1))]
            for k, _ in enumerate(names[1:]):       # distractors: the first one is pushed 5 cm
                dx = 0.05 if (self.lifted and k == 0) else 0.0
                out.append(GroundTruth(0, "", self.t, (0.8 + dx, 0.2, 0.74), (0, 0, 0, 1),
                                       (0.6, -0.1, z + 0.1)))
            return out
        return read

    def grasp(self, object_class):
        time.sleep(0.3)                                  # the poller samples meanwhile
        self.lifted = True
        time.sleep(0.2)
        return {"success": True, "code": 0, "code_name": "SUCCESS", "message": "held",
                "final_error": 0.004, "duration": 20.0, "servo_time": 5.0, "recoveries": 0,
                "recovery_log": [], "log": self.log_path, "plot": ""}


def _worker_on_fake_ros(tmp_path, trial, ros):
    args = argparse.Namespace(work_dir=str(tmp_path / "w0"), out=str(tmp_path), name="w0")
    w = Worker(args, ros)
    # a stand-in for a running stack with the trial's configuration: no launch needed
    w.stack, w.stack_config = subprocess.Popen(["sleep", "60"]), trial.stack
    try:
        return w.run_trial(trial)
    finally:
        w.stack.kill()
        w.stack.wait()


def test_worker_runs_a_trial_scores_the_lift_and_keeps_the_files(tmp_path):
    trial = parse({"distractors": [{"object": "orange", "position": [0.3, 0.3]}],
                   "trials": [{"object": "water_bottle", "position": [0, 0.1]}]}).trials[0]
    episodes = tmp_path / "episodes"
    episodes.mkdir()
    (episodes / "0001_bottle.csv").write_text("t\n")
    (episodes / "0001_bottle_events.csv").write_text("state\n")
    ros = FakeRos(str(episodes / "0001_bottle.csv"))
    raw = _worker_on_fake_ros(tmp_path, trial, ros)
    assert raw["abort"] is None and not raw["stack_launched"]
    assert ros.spawned == [("water_bottle", "water_bottle"), ("orange", "distractor0_orange")]
    assert raw["grasp"]["code_name"] == "SUCCESS" and raw["lift_height"] == pytest.approx(0.05)
    assert raw["sim_time"] > trial.settle_time
    trial_dir = tmp_path / "trials" / trial.dirname
    assert raw["log"] == os.path.join("trials", trial.dirname, "0001_bottle.csv")
    assert (trial_dir / "0001_bottle_events.csv").exists()
    assert (trial_dir / "ground_truth.csv").read_text().startswith("sim_time_s,x_m,y_m,z_m")
    assert ros.table == (0.74, 1.2, 0.8)
    assert raw["object_names"] == ["water_bottle", "distractor0_orange"]
    assert 0.0 < raw["time_to_lift"] < raw["sim_time"] and raw["calibration"] is None
    r = make_result(trial, raw)
    assert r["time_to_lift"] == raw["time_to_lift"]
    assert r["success_raw"] and r["code"] == 0 and r["grasped"] == "target"
    # the fake pushes the first distractor 5 cm: the benchmark counts the trial as failed
    assert r["distractor_disturbed"] and r["disturbed_distractors"] == ["distractor0_orange"]
    assert not r["success"]


def test_worker_reports_a_failed_service_call_as_an_abort(tmp_path):
    trial = parse({"trials": [{"object": "orange", "position": [0, 0.1]}]}).trials[0]
    raw = _worker_on_fake_ros(tmp_path, trial, FakeRos("", fail=ServiceFailure("no reply")))
    assert raw["abort"] == "reset call failed: no reply"
    assert make_result(trial, raw)["code_name"] == "ABORTED"


FAKE_CALIBRATION = """#!/bin/sh
# fake `rosrun vs_grasping calibrate_arm_mount --execute --out FILE`: FAIL=1 fails
echo "$@" >> "$(dirname "$0")/rosrun.calls"
[ -n "$FAIL" ] && { echo '{"code": -3, "message": "too few poses"}'; exit 1; }
echo 'arm_mount_correction: "0 0.08 0 0 0 0"' > "$5"
echo 'some log line'
echo '{"code": 0, "message": "ok", "arm_mount_error_estimate": [0, -0.08, 0, 0, 0, 0],
 "residual_mm_median": 0.2, "poses_used": 12}' | tr -d '\n'; echo
"""


def test_worker_calibrates_a_stack_that_asks_and_relaunches_it_corrected(tmp_path,
                                                                        monkeypatch):
    trial = parse({"calibrate": True, "arm_mount_error": "0 -0.08 0 0 0 0",
                   "trials": [{"object": "orange", "position": [0, 0.1]}]}).trials[0]
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "roslaunch").write_text('#!/bin/sh\necho "$@" >> "$(dirname "$0")/roslaunch.calls"'
                                       '\nexec sleep 60\n')
    (bin_dir / "rosrun").write_text(FAKE_CALIBRATION)
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    monkeypatch.setenv("PATH", "%s:%s" % (bin_dir, os.environ["PATH"]))
    args = argparse.Namespace(work_dir=str(tmp_path / "w0"), out=str(tmp_path), name="w0",
                              launch="sim_grasp.launch", launch_arg=[], real_time_factor=0.0,
                              startup_timeout=10.0, calibration_timeout=30.0)
    events = []
    w = Worker(args, FakeRos(""), events.append)
    try:
        assert w.ensure_stack(trial)
        calls = bin_dir / "roslaunch.calls"
        deadline = time.monotonic() + 10.0          # the fake writes once the process runs
        while len(calls.read_text().splitlines()) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        launches = calls.read_text().splitlines()
        assert len(launches) == 2 and "arm_mount_correction" not in launches[0]
        path = glob.glob(os.path.join(args.work_dir, "calibration_*_01.yaml"))[0]
        assert launches[1].endswith("arm_mount_correction:=%s log_dir:=%s real_time_factor:=0"
                                    % (path, w.episodes))
        assert "--execute --out %s" % path in (bin_dir / "rosrun.calls").read_text()
        assert w.calibration["arm_mount_error_estimate"][1] == -0.08
        assert w.calibration["file"] == path
        assert any("calibrated" in e and "0.2" in e for e in events)
        assert not w.ensure_stack(trial)                # calibrated once per stack
        # a failed calibration aborts (the stack is stopped, the next trial tries again)
        w.stop_stack()
        monkeypatch.setenv("FAIL", "1")
        raw = w.run_trial(trial)
        assert raw["stack_start_failed"] and "too few poses" in raw["abort"]
        assert not w.stack_alive() and w.calibration is None
    finally:
        w.stop_stack()


def test_stopping_a_stack_kills_the_nodes_that_left_its_process_group(tmp_path):
    # roslaunch puts each node in a session of its own; a launcher that ignores SIGINT (as one
    # busy shutting down does) is killed, and its nodes must not outlive it
    pid_file = tmp_path / "node.pid"
    proc = subprocess.Popen(["bash", "-c", "trap '' INT; setsid sleep 300 & echo $! > %s; "
                             "sleep 300" % pid_file], start_new_session=True)
    deadline = time.monotonic() + 10.0
    while not (pid_file.exists() and pid_file.read_text().strip()) and \
            time.monotonic() < deadline:
        time.sleep(0.05)
    node = int(pid_file.read_text())
    while os.getpgid(node) == os.getpgid(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)                                  # until setsid has run
    assert os.getpgid(node) != os.getpgid(proc.pid)
    stop_process_group(proc, grace=0.5)
    assert proc.poll() is not None
    deadline = time.monotonic() + 5.0
    while os.path.exists("/proc/%d" % node) and time.monotonic() < deadline:
        with open("/proc/%d/stat" % node) as f:
            if f.read().split(")")[-1].split()[0] == "Z":    # a zombie: killed, not reaped
                break
        time.sleep(0.05)
    assert not os.path.exists("/proc/%d" % node) or \
        open("/proc/%d/stat" % node).read().split(")")[-1].split()[0] == "Z"


# ------------------------------------------------------------------------------ runner
def _write_scenario(tmp_path, n_objects=6):
    objects = ["water_bottle", "tall_mug", "coffee_cup", "espresso_cup", "orange", "tall_mug"]
    data = {"seed": 4, "groups": [
        {"name": "a", "visual_feedback": False,
         "trials": [{"object": o, "position": [0.0, 0.1]} for o in objects[:n_objects // 2]]},
        {"name": "b", "trials": [{"object": o, "position": [0.125, 0.2]}
                                 for o in objects[n_objects // 2:n_objects]]}]}
    p = tmp_path / "scen.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def _run(scenario, out, workers=1, env=None, extra=()):
    from vs_grasping.bench import benchmark_runner
    old = dict(os.environ)
    os.environ.update(env or {})
    try:
        return benchmark_runner.main(
            ["--scenario", scenario, "--out", str(out), "--workers", str(workers),
             "--base-port", "23811"] + list(extra),
            worker_argv=[sys.executable, os.path.abspath(__file__), "--fake-worker"])
    finally:
        os.environ.clear()
        os.environ.update(old)


def _content(doc):
    drop = ("wall_time", "worker")
    return [{k: v for k, v in r.items() if k not in drop} for r in doc["trials"]]


def test_runner_parallel_results_equal_serial(tmp_path):
    scen = _write_scenario(tmp_path)
    assert _run(scen, tmp_path / "serial", 1) == 0
    assert _run(scen, tmp_path / "par", 3) == 0
    a = json.loads((tmp_path / "serial" / "results.json").read_text())
    b = json.loads((tmp_path / "par" / "results.json").read_text())
    assert len(a["trials"]) == 6 and a["complete"]
    assert _content(a) == _content(b)
    assert len({r["worker"] for r in b["trials"]}) > 1
    assert b["summary"]["workers"] == 3 and b["summary"]["wall_time_s"] > 0
    assert (tmp_path / "par" / "summary.md").exists()


def test_runner_resumes_and_marks_a_dead_worker_aborted(tmp_path):
    scen = _write_scenario(tmp_path)
    out = tmp_path / "run"
    # the worker dies on trial 2: that trial is ABORTED, the others still run
    assert _run(scen, out, 1, env={"FAKE_DIE_ON": "2"}) == 0
    doc = json.loads((out / "results.json").read_text())
    assert [r["index"] for r in doc["trials"]] == list(range(6))
    r2 = doc["trials"][2]
    assert r2["code_name"] == "ABORTED" and "worker w0 died" in r2["message"]
    assert [r["code_name"] for r in doc["trials"]].count("ABORTED") == 1
    # rerun: nothing left (the fake records every trial it runs in FAKE_LOG)
    log = tmp_path / "ran.txt"
    assert _run(scen, out, 2, env={"FAKE_LOG": str(log)}) == 0
    assert not log.exists()
    # --retry-aborted reruns exactly the aborted one
    assert _run(scen, out, 2, env={"FAKE_LOG": str(log)}, extra=["--retry-aborted"]) == 0
    assert log.read_text().split() == ["2"]
    doc = json.loads((out / "results.json").read_text())
    assert doc["trials"][2]["code_name"] != "ABORTED"
    assert len(doc["summary"]["runs"]) == 3


def test_runner_ctrl_c_keeps_finished_trials_and_waits_for_workers(tmp_path):
    """SIGINT while trial 2 runs: exit 130, trials 0-1 kept, the worker's cleanup finished."""
    scen, out = _write_scenario(tmp_path), tmp_path / "run"
    code = ("import sys; from vs_grasping.bench import benchmark_runner as r; "
            "sys.exit(r.main(sys.argv[1:], worker_argv=[sys.executable, %r, '--fake-worker']))"
            % os.path.abspath(__file__))
    env = dict(os.environ, FAKE_HANG_ON="2", FAKE_CLEANUP=str(tmp_path / "cleaned"))
    proc = subprocess.Popen([sys.executable, "-c", code, "--scenario", scen, "--out", str(out),
                             "--base-port", "23911"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    # the runner, its worker and two fake trials: seconds, but minutes on a starved machine
    while not (tmp_path / "hanging").exists():
        assert time.monotonic() - t0 < 240 and proc.poll() is None, proc.communicate()[0]
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    output = proc.communicate(timeout=60)[0]
    assert proc.returncode == 130, output
    assert (tmp_path / "cleaned").exists(), "the runner did not wait for the worker's cleanup"
    doc = json.loads((out / "results.json").read_text())
    assert [r["index"] for r in doc["trials"]] == [0, 1] and not doc["complete"]
    assert doc["summary"]["runs"][-1]["interrupted"]
    assert [t.index for t in ResultStore(str(out), load_scenario(scen)).pending()] \
        == [2, 3, 4, 5]


def test_runner_refuses_a_bad_scenario(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("trials:\n  - {object: mug, position: [0, 0.1]}\n")
    assert _run(str(p), tmp_path / "out") == 2
    assert "trials[0].object: unknown object 'mug'" in capsys.readouterr().err


# ------------------------------------------------------------------------------ fake worker
def _fake_worker(argv):
    """The worker protocol without ROS (see benchmark_worker): answers each trial at once."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--name")
    args, _ = ap.parse_known_args(argv)

    def on_term(signum, _frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        time.sleep(2.0)                                  # a stack takes a while to shut down
        if os.environ.get("FAKE_CLEANUP"):
            open(os.environ["FAKE_CLEANUP"], "w").close()
        os._exit(143)
    signal.signal(signal.SIGTERM, on_term)
    out = sys.stdout
    out.write(json.dumps({"type": "ready"}) + "\n")
    out.flush()
    for line in sys.stdin:
        msg = json.loads(line)
        if msg["cmd"] == "quit":
            break
        t = Trial.from_dict(msg["trial"])
        if os.environ.get("FAKE_LOG"):
            with open(os.environ["FAKE_LOG"], "a") as f:
                f.write("%d\n" % t.index)
        if str(t.index) == os.environ.get("FAKE_DIE_ON"):
            os._exit(3)
        if str(t.index) == os.environ.get("FAKE_HANG_ON"):
            open(os.path.join(os.path.dirname(os.environ["FAKE_CLEANUP"]), "hanging"), "w").close()
            time.sleep(600)
        out.write(json.dumps({"type": "result", "index": t.index,
                              "raw": fake_raw(t, args.name)}) + "\n")
        out.flush()


if __name__ == "__main__" and "--fake-worker" in sys.argv:
    _fake_worker(sys.argv[1:])
