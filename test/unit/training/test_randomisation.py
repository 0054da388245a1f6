"""Training-data randomisation (vs_grasping.training.dataset; pybullet and numpy, no torch):
randomised instances of the benchmark objects' classes, never the evaluation-only objects, and
the unseen-instance evaluation set. TinyRenderer only (CI may have no EGL)."""
import math

import numpy as np
import pytest

from vs_grasping.sim.objects import BENCHMARK_OBJECTS, EVALUATION_ONLY, OBJECTS
from vs_grasping.training import dataset as ds

# class -> (height range, width range), m (dataset.randomised_spec)
RANGES = {"bottle": ((0.12, 0.25), (0.044, 0.09)), "cup": ((0.05, 0.13), (0.05, 0.10)),
          "orange": ((0.06, 0.09), (0.06, 0.09))}


def _instances(n=60, seed=0):
    rng = np.random.default_rng(seed)
    return [(oid, ds.randomised_spec(OBJECTS[oid], rng))
            for _ in range(n) for oid in BENCHMARK_OBJECTS]


def _top(spec):
    return max(p.position[2] + (p.size[1] / 2 if p.shape == "cylinder" else
                                p.size[0] if p.shape == "sphere" else p.size[2] / 2)
               for p in spec.parts)


def test_randomised_instances_keep_the_class_and_stay_in_range():
    for oid, spec in _instances():
        assert spec.class_name == OBJECTS[oid].class_name
        assert spec.object_id == oid + "~random"
        (h0, h1), (w0, w1) = RANGES[spec.class_name]
        assert h0 - 1e-9 <= spec.height <= h1 + 1e-9, (oid, spec.height)
        assert w0 - 1e-9 <= spec.width <= w1 + 1e-9, (oid, spec.width)
        assert _top(spec) == pytest.approx(spec.height, abs=0.015)   # lids, stems poke out a bit
        for p in spec.parts:
            assert p.shape in ("cylinder", "box", "sphere")
            assert all(s > 0 and math.isfinite(s) for s in p.size)
            assert len(p.rgba) == 4 and all(0.0 <= c <= 1.0 for c in p.rgba)
            assert p.position[2] >= -1e-9                           # nothing under the table top
        assert spec.parts[0].collides


def test_randomisation_varies_what_tells_instances_apart():
    inst = _instances(80)
    cups = [s for oid, s in inst if s.class_name == "cup"]
    handles = [any(p.shape == "box" for p in s.parts) for s in cups]
    assert 0.3 < np.mean(handles) < 0.8                            # present and absent
    sides = {tuple(np.sign(np.round(p.position[:2], 6))) for s in cups for p in s.parts
             if p.shape == "box"}
    assert {(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)} <= sides
    body_radii = [sorted({p.size[0] for p in s.parts if p.shape == "cylinder" and p.collides})
                  for s in cups]
    tapered = [len(r) >= 3 for r in body_radii]                    # stacked widening cylinders
    assert 0.2 < np.mean(tapered) < 0.6
    for s in cups:
        stacked = [p for p in s.parts if p.shape == "cylinder" and p.collides]
        assert all(a.size[0] <= b.size[0] + 1e-12 for a, b in zip(stacked, stacked[1:]))
    # colours: many hues per class, not the catalogue's
    for cls in ("bottle", "cup"):
        colours = {tuple(np.round(s.parts[0].rgba[:3], 2)) for _, s in inst if s.class_name == cls}
        assert len(colours) > 40
    heights = [s.height for _, s in inst if s.class_name == "bottle"]
    assert max(heights) - min(heights) > 0.09
    oranges = [s.parts[0].size[0] for _, s in inst if s.class_name == "orange"]
    assert 2 * min(oranges) < 0.065 and 2 * max(oranges) > 0.085


def test_randomisation_is_deterministic_for_a_seed():
    a, b = _instances(5, seed=3), _instances(5, seed=3)
    assert a == b
    assert a != _instances(5, seed=4)


def test_evaluation_only_objects_are_never_randomised_into_training():
    rng = np.random.default_rng(0)
    for oid in EVALUATION_ONLY:
        with pytest.raises(ValueError, match="evaluation-only"):
            ds.randomised_spec(OBJECTS[oid], rng)
    assert not set(EVALUATION_ONLY) & set(BENCHMARK_OBJECTS)


def test_footprint_includes_the_handle():
    mug = OBJECTS["tall_mug"]
    assert ds.footprint_radius(mug) == pytest.approx(math.hypot(0.058, 0.007))
    assert ds.footprint_radius(OBJECTS["orange"]) == pytest.approx(0.0375)


@pytest.fixture(scope="module")
def sim():
    from vs_grasping.sim.simulator import SimConfig, Simulator
    s = Simulator(SimConfig(renderer="tiny"))
    yield s
    s.close()


def test_training_layouts_draw_only_benchmark_objects(sim):
    rng = np.random.default_rng(1)
    randomised = 0
    for _ in range(150):
        lay = ds.sample_layout(sim, rng, randomise=True)
        assert len(lay.specs) == len(lay.objects) >= 1
        for (oid, *_), spec in zip(lay.objects, lay.specs):
            assert oid in BENCHMARK_OBJECTS
            assert spec.object_id.split("~")[0] == oid
            assert spec.class_name == OBJECTS[oid].class_name
            randomised += spec.object_id.endswith("~random")
    assert randomised > 0
    lay = ds.sample_layout(sim, np.random.default_rng(2), randomise=False)
    assert all(s is OBJECTS[o[0]] for o, s in zip(lay.objects, lay.specs))


def test_spawned_spec_renders_like_the_simulators_object(sim):
    """spawn_spec (the training bodies) draws a catalogue object where spawn_object does."""
    k = sim.config.camera
    sim.reset(remove_objects=True)
    name = sim.spawn_object("tall_mug", 0.0, 0.1, 0.4)
    ds.aim_head(sim, ds.pan_toward(sim, 0.0, 0.1))
    _, seg = ds.render_lit(sim, {})
    ref = ds.visible_box(seg, sim.bodies[name])
    sim.remove_object(name)
    body = ds.spawn_spec(sim, OBJECTS["tall_mug"], 0.0, 0.1, 0.4)
    _, seg = ds.render_lit(sim, {})
    box = ds.visible_box(seg, body)
    sim.client.removeBody(body)
    assert ref is not None and box is not None
    np.testing.assert_allclose(box[:4], ref[:4], atol=1.0)
    assert 0 <= box[0] < box[2] <= k.width and 0 <= box[1] < box[3] <= k.height


def test_generated_training_images_are_labelled_randomised_instances(tmp_path):
    recs = ds.generate(str(tmp_path), 2, seed=5, renderer="tiny", randomise=True,
                       views_per_layout=1, layouts_per_table=1, log_every=0)
    assert len(recs) == 2 and all((tmp_path / r["file"]).is_file() for r in recs)
    heights = {r["table_height"] for r in recs}
    assert len(heights) == 2                                       # a new table per layout
    lo, hi = ds.TRAIN_TABLE_HEIGHTS
    assert all(lo <= h <= hi or h == ds.DEFAULT_TABLE_HEIGHT for h in heights)
    w, h = ds.STORE_SIZE
    for r in recs:
        assert len(r["objects"]) == len(r["labels"])
        for (c, x1, y1, x2, y2), o in zip(r["labels"], r["objects"]):
            assert o.split("~")[0] in BENCHMARK_OBJECTS
            assert ds.CLASS_NAMES[c] == OBJECTS[o.split("~")[0]].class_name
            assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h
    assert sum(len(r["labels"]) for r in recs) >= 1
    assert ds.load_records(str(tmp_path), "img") == recs


def test_unseen_scenes_show_only_evaluation_objects():
    scenes = ds.unseen_scenes(3, seed=7, renderer="tiny", scenes_per_table=2)
    assert [s["kind"] for s in scenes] == list(ds.UNSEEN_KINDS)
    assert len({s["table_height"] for s in scenes}) == 2
    for s in scenes:
        lo, hi = ds.UNSEEN_TABLE_HEIGHTS
        assert lo <= s["table_height"] <= hi
        assert s["rgb"].shape == (480, 640, 3)
        assert set(s["objects"]) <= set(EVALUATION_ONLY)
        for (c, *_), o in zip(s["labels"], s["objects"]):
            assert ds.CLASS_NAMES[c] == OBJECTS[o].class_name
    assert len(scenes[0]["objects"]) <= 1                          # alone
    assert sum(len(s["labels"]) for s in scenes) >= 2
