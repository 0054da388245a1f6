"""Object localizer core (no master): the 45 benchmark scenes against ground truth, the depth /
ray arithmetic, and the approach handling (lock, hand mask, outlier gate, hold).

Ground-truth reference point (vs_grasping.training.dataset.reference_point): the first point of
the object's true surface (its primitives at the true pose) on the camera ray through the centre
of the object's true visible box (the box of its pixels in the simulator's segmentation mask):
the visible surface point at the box centre. For an upright cylinder that is the front face, a
radius in front of the axis, where the box-centre ray meets it; for the orange the near side of
the sphere on that ray. The localizer measures the same point (depth at the box centre along the
box-centre ray) with its own box and a percentile depth, so its error against this reference is
its detection error plus its depth-sampling error.
"""
import os

import numpy as np
import pytest

from vs_grasping import PACKAGE_ROOT
from vs_grasping.perception import localizer as loc
from vs_grasping.params import fill_dataclass
from vs_grasping.perception.detector import Detection, Detector
from vs_grasping.perception.object_stream import LocalizerParams, ObjectStream
from vs_grasping.robot.camera import CameraIntrinsics
from vs_grasping.sim.simulator import SimConfig, Simulator
from vs_grasping.training import dataset as ds

MODEL = os.path.join(PACKAGE_ROOT, "models", "vs_grasping_yolo.onnx")
MEDIAN_TOL, WORST_TOL = 0.015, 0.030     # m


@pytest.fixture(scope="module")
def detector():
    return Detector(MODEL, threads=1)


@pytest.fixture(scope="module")
def scenes():
    """The 45 benchmark scenes rendered as the bridge does (renderer auto: EGL when it loads),
    each object alone, head panned toward it: [(scene, rgb, depth, reference point, gt box)]."""
    out = []
    with Simulator(SimConfig(renderer="auto")) as sim:
        for scene in ds.benchmark_scenes():
            name = ds.setup_benchmark_scene(sim, scene)
            rgb, depth, seg = sim.render(segmentation=True)
            ref, box = ds.reference_point(sim, name, seg)
            assert ref is not None, scene
            out.append((scene, rgb, depth, ref, np.array(box[:4])))
    return out


def geometry():
    k = CameraIntrinsics()
    return loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height)


def test_45_benchmark_scenes_found_and_localized(detector, scenes):
    cam = geometry()
    errors, missed = [], []
    for scene, rgb, depth, ref, _ in scenes:
        core = loc.ObjectLocalizer(detector.class_names)
        assert core.set_target(scene.class_name)[0]
        res = core.update(detector.detect(rgb, [scene.class_name]), depth, cam, 0.0)
        if res.status != loc.DETECTED:
            missed.append((scene, res.message))
            continue
        errors.append(np.linalg.norm(res.point - ref))
    assert not missed, missed
    assert len(errors) == 45
    errors = np.array(errors)
    assert np.median(errors) <= MEDIAN_TOL, np.round(errors, 4)
    assert errors.max() <= WORST_TOL, np.round(errors, 4)


def test_benchmark_boxes_match_the_true_visible_boxes(detector, scenes):
    from vs_grasping.perception.detector import box_iou
    ious = []
    for scene, rgb, _, _, gt in scenes:
        dets = detector.detect(rgb, [scene.class_name])
        ious.append(box_iou([dets[0].box], [gt])[0, 0] if dets else 0.0)
    assert min(ious) >= 0.6, np.round(ious, 2)


def test_benchmark_scenes_are_not_training_layouts():
    for s in ds.benchmark_scenes():
        assert ds.is_benchmark_like([(s.object_id, s.x, s.y, s.yaw)], 0)
    assert not ds.is_benchmark_like([("orange", 0.0, 0.1, 0.5)], 0)
    assert not ds.is_benchmark_like([("orange", 0.0, 0.1, 0.0)], 1)


# ------------------------------------------------------------------------ depth and ray
def plane_depth(z=1.0, shape=(480, 640)):
    return np.full(shape, z, np.float32)


def det(box, name="cup", score=0.9):
    return Detection(1, name, score, np.array(box, float))


def test_point_is_depth_times_ray_scaled_to_unit_z():
    """A box in the image corner on a plane at z = 1.2 m: g.z must be 1.2 (a unit-length ray
    times the depth would give 1.2 / |r| ~ 1.07 m there)."""
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"])
    core.set_target("cup")
    res = core.update([det([20, 20, 60, 60])], plane_depth(1.2), cam, 0.0)
    assert res.status == loc.DETECTED
    k = CameraIntrinsics()
    u, v = 39.5, 39.5                                    # box centre, ROS pixel coordinates
    np.testing.assert_allclose(res.point, [1.2 * (u - k.cx) / k.fx, 1.2 * (v - k.cy) / k.fy, 1.2],
                               atol=1e-9)


def test_percentile_of_valid_depths_in_the_central_region():
    cfg = loc.LocalizerConfig(central_fraction=0.5, depth_percentile=25.0)
    depth = np.full((100, 100), 5.0, np.float32)         # outside the central region: ignored
    box = (20, 20, 60, 60)                               # central region: pixels 30..49
    vals = np.linspace(1.0, 2.0, 400, dtype=np.float32).reshape(20, 20)
    vals[:, :5] = np.nan                                 # invalid
    vals[:5, 5:] = 0.0                                   # invalid
    depth[30:50, 30:50] = vals
    d, n, (rows, cols) = loc.sample_depth(depth, box, cfg)
    assert (rows, cols) == (slice(30, 50), slice(30, 50))
    valid = vals[np.isfinite(vals) & (vals > 0.1)]
    assert n == valid.size == 15 * 15
    assert d == pytest.approx(np.percentile(valid, 25))
    none, n0, _ = loc.sample_depth(np.zeros((100, 100), np.float32), box, cfg)
    assert none is None and n0 == 0


def test_no_valid_depth_and_not_detected_are_reported():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup", "bottle"])
    core.set_target("cup")
    res = core.update([det([100, 100, 140, 140])], np.full((480, 640), np.nan, np.float32), cam, 0)
    assert res.status == loc.NO_VALID_DEPTH and not res.has_point
    res = core.update([det([100, 100, 140, 140], "bottle")], plane_depth(), cam, 0.1)
    assert res.status == loc.NOT_DETECTED and "cup" in res.message
    assert core.set_target("banana") == (False, "unknown class 'banana' (model classes: cup, bottle)")
    assert core.update([], plane_depth(), cam, 0.2).status == loc.UNKNOWN_CLASS
    core.set_target("")
    assert core.update([], plane_depth(), cam, 0.3).status == loc.IDLE


def test_without_a_base_transform_the_box_nearest_to_the_camera_is_used():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup", "bottle"])
    core.set_target("cup")
    dets = [det([0, 0, 20, 20], score=0.8), det([300, 200, 340, 240], score=0.4),
            det([500, 300, 540, 340], "bottle", 0.99)]
    res = core.update(dets, plane_depth(), cam, 0.0)          # the corner box is farther
    np.testing.assert_allclose(res.box, [300, 200, 340, 240])
    assert res.score == pytest.approx(0.4) and "nearest of 2 'cup' boxes" in res.message


# Clutter: three cups in a row on the table, seen by a camera 1 m above base_link's origin looking
# along base x (optical z = base x, optical x = -base y, optical y = -base z).
BASE_FROM_CAMERA = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0],
                             [0.0, -1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
CUPS = {"near": ([100, 220, 140, 260], 0.6), "mid": ([300, 220, 340, 260], 0.9),
        "far": ([500, 220, 540, 260], 1.2)}                  # box, depth m (= base x)


def cups_frame(*names, scores=None):
    depth = plane_depth(3.0)
    dets = []
    for n in names:
        box, d = CUPS[n]
        depth[box[1]:box[3], box[0]:box[2]] = d
        dets.append(det(box, score=(scores or {}).get(n, 0.9)))
    return dets, depth


def base_x(res):
    """The result's g in base_link x (m): which cup it is."""
    return (BASE_FROM_CAMERA[:3, :3] @ res.point + BASE_FROM_CAMERA[:3, 3])[0]


def test_clutter_the_cup_nearest_to_the_robot_is_chosen_and_kept():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"])
    core.set_target("cup")
    # three cups: the nearest, although the far one scores higher
    res = core.update(*cups_frame("far", "near", "mid", scores={"far": 0.95, "near": 0.5}),
                      cam, 0.0, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.DETECTED and "nearest of 3 'cup' boxes" in res.message
    assert base_x(res) == pytest.approx(0.6, abs=1e-3)
    # the far and middle ones flicker: the near one stays chosen in every image
    for t, names in enumerate([("near",), ("near", "far"), ("mid", "near"), ("near",)]):
        res = core.update(*cups_frame(*names), cam, 0.1 * (t + 1),
                          base_from_camera=BASE_FROM_CAMERA)
        assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.6, abs=1e-3)
    # the chosen one missing from an image: not reported as one of the others
    res = core.update(*cups_frame("mid", "far"), cam, 1.0, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.NOT_DETECTED and not res.has_point
    assert "chosen 'cup' not in view" in res.message
    # the head turns (the same class announced again): the base_link choice is kept
    core.set_target("cup")
    res = core.update(*cups_frame("mid", "far"), cam, 1.1, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.NOT_DETECTED
    res = core.update(*cups_frame("near", "mid"), cam, 1.2, base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.6, abs=1e-3)
    # a new request ("" in between) chooses afresh among what it sees
    core.set_target("")
    core.set_target("cup")
    res = core.update(*cups_frame("mid", "far"), cam, 1.3, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.9, abs=1e-3)


def test_clutter_a_nearer_cup_coming_into_view_replaces_the_choice_after_switch_frames():
    cam = geometry()
    cfg = loc.LocalizerConfig(switch_frames=3)
    core = loc.ObjectLocalizer(["cup"], cfg)
    core.set_target("cup")
    res = core.update(*cups_frame("mid", "far"), cam, 0.0, base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.9, abs=1e-3)          # the nearest in view
    for t in (0.1, 0.2):                                        # one flicker is not enough
        res = core.update(*cups_frame("near", "mid", "far"), cam, t,
                          base_from_camera=BASE_FROM_CAMERA)
        assert base_x(res) == pytest.approx(0.9, abs=1e-3)
    res = core.update(*cups_frame("near", "mid"), cam, 0.3, base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.6, abs=1e-3) and "switched" in res.message
    res = core.update(*cups_frame("mid", "far"), cam, 0.4, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.NOT_DETECTED                       # never back to a farther one
    # a near flicker that does not last resets its count
    core.set_target("")
    core.set_target("cup")
    core.update(*cups_frame("mid"), cam, 1.0, base_from_camera=BASE_FROM_CAMERA)
    for t, names in enumerate([("near", "mid"), ("mid",), ("near", "mid"), ("near", "mid")]):
        res = core.update(*cups_frame(*names), cam, 1.1 + 0.1 * t,
                          base_from_camera=BASE_FROM_CAMERA)
        assert base_x(res) == pytest.approx(0.9, abs=1e-3)


def test_clutter_choice_in_tracking_mode_is_not_gated_as_an_outlier():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(target_tracking=True, switch_frames=1))
    core.set_target("cup")
    core.update(*cups_frame("mid"), cam, 0.0, base_from_camera=BASE_FROM_CAMERA)
    res = core.update(*cups_frame("near", "mid"), cam, 0.1, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.6, abs=1e-3)
    res = core.update(*cups_frame("mid"), cam, 0.2, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.HELD and base_x(res) == pytest.approx(0.6, abs=1e-3)


def cup_hand(name, cam):
    """A hand sphere (camera frame) in front of the named cup, covering its whole box centre."""
    box, d = CUPS[name]
    u, v = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
    return [loc.HandSphere((d - 0.1) * cam.ray(u - 0.5, v - 0.5), 0.06)]


def test_clutter_a_box_on_the_hand_never_replaces_the_choice():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(switch_frames=1))
    core.set_target("cup")
    res = core.update(*cups_frame("mid"), cam, 0.0, base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.9, abs=1e-3)      # chosen with the arm away
    hand = cup_hand("near", cam)        # the detector's box on the fingers, nearer the robot
    mask = loc.hand_mask(cam, hand, (480, 640))
    rows, cols = loc.central_region(np.array(CUPS["near"][0], float), 0.5, mask.shape)
    assert mask[rows, cols].mean() > 0.9
    for t in (0.1, 0.2, 0.3):
        res = core.update(*cups_frame("near", "mid"), cam, t, hand=hand,
                          base_from_camera=BASE_FROM_CAMERA)
        assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.9, abs=1e-3)
    # the same nearer box with the hand away is a cup that came into view: it replaces the choice
    res = core.update(*cups_frame("near", "mid"), cam, 0.4, base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.6, abs=1e-3) and "switched" in res.message


def test_clutter_the_chosen_object_is_followed_when_the_hand_covers_it():
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(target_tracking=True))
    core.set_target("cup")
    core.update(*cups_frame("mid"), cam, 0.0, base_from_camera=BASE_FROM_CAMERA)
    res = core.update(*cups_frame("mid"), cam, 0.1, hand=cup_hand("mid", cam),
                      base_from_camera=BASE_FROM_CAMERA)
    assert res.has_point and base_x(res) == pytest.approx(0.9, abs=1e-3)
    assert res.status == loc.HELD and res.occluded_fraction > 0.5


def labelled_frame(**classes):
    """cups_frame with each named object's box labelled with the given class, e.g.
    labelled_frame(near="cup", mid="bottle")."""
    dets, depth = cups_frame(*classes)
    for d, name in zip(dets, classes.values()):
        d.class_name = name
    return dets, depth


def test_class_votes_drop_an_object_seen_as_another_class_from_other_views():
    """The near object (an unseen bottle) is called a cup from the first view only; the mid
    one is a cup from every view. Once most views call the near one a bottle, the choice drops
    it and takes the mid cup, although that one is farther from the robot."""
    cam = geometry()
    core = loc.ObjectLocalizer(["bottle", "cup"], loc.LocalizerConfig(switch_frames=3))
    core.set_target("cup")
    res = core.update(*labelled_frame(near="cup", mid="cup"), cam, 0.0,
                      base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.6, abs=1e-3)      # one view: the nearest cup
    res = core.update(*labelled_frame(near="bottle", mid="cup"), cam, 0.1,
                      base_from_camera=BASE_FROM_CAMERA)   # cup 1, bottle 1: no majority
    assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.9, abs=1e-3)
    assert "dropped the object chosen before: seen as" in res.message, res.message
    res = core.update(*labelled_frame(near="bottle", mid="cup"), cam, 0.2,
                      base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.9, abs=1e-3)
    # the near one called a cup again in one view does not win it back (cup 2 of 4 views)
    res = core.update(*labelled_frame(near="cup", mid="cup"), cam, 0.3,
                      base_from_camera=BASE_FROM_CAMERA)
    assert base_x(res) == pytest.approx(0.9, abs=1e-3)
    # off (class_vote_fraction 0): the nearest box of the class, whatever other views said
    core = loc.ObjectLocalizer(["bottle", "cup"], loc.LocalizerConfig(class_vote_fraction=0.0))
    core.set_target("cup")
    for t in (0.0, 0.1, 0.2):
        core.update(*labelled_frame(near="bottle", mid="cup"), cam, t,
                    base_from_camera=BASE_FROM_CAMERA)
    res = core.update(*labelled_frame(near="cup", mid="cup"), cam, 0.3,
                      base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.DETECTED


def test_class_votes_an_object_only_ever_seen_as_another_class_is_never_a_candidate():
    cam = geometry()
    core = loc.ObjectLocalizer(["bottle", "cup"])
    core.set_target("cup")
    for t in (0.0, 0.1, 0.2):
        core.update(*labelled_frame(near="bottle"), cam, t, base_from_camera=BASE_FROM_CAMERA)
    res = core.update(*labelled_frame(near="cup"), cam, 0.3, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.NOT_DETECTED and "bottle 3, cup 1" in res.message, res.message
    # a new request forgets the votes
    core.set_target("")
    core.set_target("cup")
    res = core.update(*labelled_frame(near="cup"), cam, 1.0, base_from_camera=BASE_FROM_CAMERA)
    assert res.status == loc.DETECTED and base_x(res) == pytest.approx(0.6, abs=1e-3)


def test_class_votes_count_per_object_in_base_link():
    votes = loc.ClassVotes(0.06)
    votes.add([("cup", np.array([0.6, 0.0, 0.8])), ("bottle", np.array([0.9, 0.0, 0.8]))])
    votes.add([("bottle", np.array([0.62, 0.01, 0.85])), ("bottle", np.array([0.9, 0.0, 0.8]))])
    assert votes.share([0.6, 0.0, 0.8], "cup") == pytest.approx(0.5)
    assert votes.share([0.9, 0.0, 0.8], "cup") == 0.0
    assert votes.share([0.3, 0.0, 0.8], "cup") == 1.0       # nothing counted there
    assert votes.names([0.61, 0.0, 0.8]) in ("cup 1, bottle 1", "bottle 1, cup 1")


def test_clutter_config_is_validated():
    for bad in (dict(association_distance=0.0), dict(switch_margin=-0.1), dict(switch_frames=0),
                dict(self_filter_fraction=0.0), dict(class_vote_fraction=1.0),
                dict(class_vote_fraction=-0.1)):
        with pytest.raises(ValueError, match=list(bad)[0]):
            loc.LocalizerConfig(**bad).validate()


def test_distorted_camera_rectifies_the_box_centre():
    import cv2
    k = CameraIntrinsics()
    dist = [0.1, -0.05, 0.001, 0.002, 0.0]
    cam = loc.CameraGeometry.from_intrinsics(k.matrix(), k.width, k.height, D=dist)
    u, v = 600.0, 40.0
    und = cv2.undistortPoints(np.array([[[u, v]]], np.float64), k.matrix(), np.array(dist))[0, 0]
    np.testing.assert_allclose(cam.ray(u, v), [und[0], und[1], 1.0], atol=1e-6)
    plain = geometry().ray(u, v)
    assert np.linalg.norm(plain - cam.ray(u, v)) > 0.01


def test_config_validation():
    with pytest.raises(ValueError, match="central_fraction"):
        loc.LocalizerConfig(central_fraction=0.0).validate()
    with pytest.raises(ValueError, match="depth_percentile"):
        loc.LocalizerConfig(depth_percentile=120).validate()
    with pytest.raises(ValueError, match="object_localizer.gate"):
        fill_dataclass(LocalizerParams, {"gate": 1.0}, "object_localizer")


def test_node_parameters_refuse_unknown_and_mistyped_keys():
    """The node's parameters (read once by ros_io.read_params -> params.fill_dataclass): the
    shipped config loads, unknown and mistyped keys are refused by name."""
    import yaml
    with open(os.path.join(PACKAGE_ROOT, "config", "object_localizer.yaml")) as f:
        p = fill_dataclass(LocalizerParams, yaml.safe_load(f), "object_localizer")
    assert p.model_path() == MODEL and p.hand_frames == ["hand_visual", "hand_tool"]
    assert p.localizer_config() == loc.LocalizerConfig()
    for bad, name in (({"threads": 1.5}, "threads"), ({"target_tracking": "no"}, "target_tracking"),
                      ({"hand_spheres": [[0, 0, 0, "r"]]}, r"hand_spheres\[0\]\[3\]"),
                      ({"score_treshold": 0.3}, "score_treshold")):
        with pytest.raises(ValueError, match="object_localizer." + name):
            fill_dataclass(LocalizerParams, bad, "object_localizer")
    with pytest.raises(ValueError, match="nms_iou"):
        fill_dataclass(LocalizerParams, {"nms_iou": 0.0})
    with pytest.raises(ValueError, match="hand_spheres"):
        fill_dataclass(LocalizerParams, {"hand_spheres": [[0, 0, 0]]})


# ------------------------------------------------------------------------ approach handling
def test_hand_mask_is_the_projected_sphere():
    cam = geometry()
    k = CameraIntrinsics()
    s = loc.HandSphere(np.array([0.1, 0.0, 1.0]), 0.05)
    mask = loc.hand_mask(cam, [s], (480, 640))
    u, v = k.fx * 0.1 + k.cx, k.cy
    radius = k.fx * 0.05 / 0.95
    assert mask[int(round(v)), int(round(u))]
    assert mask[int(round(v)), int(round(u + radius - 2))]
    assert not mask[int(round(v)), int(round(u + radius + 2))]
    assert not loc.hand_mask(cam, [loc.HandSphere(np.array([0, 0, -1.0]), 0.1)], (480, 640)).any()
    assert loc.hand_mask(cam, [loc.HandSphere(np.array([0, 0, 0.05]), 0.1)], (480, 640)).all()


@pytest.fixture()
def cup_scene(detector, scenes):
    """The coffee cup at grid (0, 0.10): its image, depth and detected box."""
    for scene, rgb, depth, ref, _ in scenes:
        if scene.object_id == "coffee_cup" and scene.x == 0.0 and scene.y == 0.10:
            dets = detector.detect(rgb, ["cup"])
            return rgb, depth, dets, ref
    raise AssertionError("scene missing")


def hand_over(point, cam_offset=(0.0, -0.02, -0.05), radius=0.05):
    """A hand sphere just in front of (toward the camera) and above the object point."""
    return [loc.HandSphere(np.asarray(point) + np.array(cam_offset), radius)]


def corrupt(depth, dets, hand, shift_px=40.0, cam=None):
    """What the fingers do to the measurement: depth in the hand region reads the fingers
    (0.3 m nearer) and the box grows over the hand."""
    cam = cam or geometry()
    mask = loc.hand_mask(cam, hand, depth.shape)
    bad = depth.copy()
    bad[mask] = np.nan_to_num(bad[mask], nan=1.0) - 0.3
    b = dets[0].box.copy()
    b[1] -= shift_px
    return bad, [Detection(dets[0].class_id, dets[0].class_name, dets[0].score, b)], mask


def test_tracking_holds_the_last_good_estimate_under_hand_occlusion(cup_scene):
    _, depth, dets, ref = cup_scene
    cam = geometry()
    core = loc.ObjectLocalizer(["bottle", "cup", "orange"], loc.LocalizerConfig(target_tracking=True))
    core.set_target("cup")
    good = core.update(dets, depth, cam, 0.0)
    assert good.status == loc.DETECTED and not good.held
    g0 = good.point.copy()
    hand = hand_over(g0)
    bad_depth, bad_dets, mask = corrupt(depth, dets, hand)
    for i in range(1, 6):
        res = core.update(bad_dets, bad_depth, cam, i * 0.1, hand)
        assert res.status == loc.HELD and res.held and res.hand_occluding
        assert res.occluded_fraction > 0.25
        np.testing.assert_array_equal(res.point, g0)
        assert "hand" in res.message and "holding" in res.message
        assert res.point_age == pytest.approx(i * 0.1)
    # the same corrupted input without the hand's pose would have moved g by centimetres
    blind = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(target_tracking=True))
    blind.set_target("cup")
    moved = blind.update(bad_dets, bad_depth, cam, 0.0).point
    assert np.linalg.norm(moved - g0) > 0.05
    # hand gone, clean image again: measured again, close to the first estimate
    away = [loc.HandSphere(g0 + [0.5, 0.0, 0.0], 0.05)]          # beside, out of the image
    assert not loc.hand_mask(cam, away, depth.shape).any()
    res = core.update(dets, depth, cam, 1.0, away)
    assert res.status == loc.DETECTED and np.linalg.norm(res.point - g0) < 1e-9


def test_tracking_masks_a_partial_occlusion_and_keeps_measuring(cup_scene):
    """A fingertip over a corner of the box centre, under the occlusion limit: its pixels are
    masked out of the depth sample, so g stays put; unmasked, they would drag it 10+ cm."""
    _, depth, dets, _ = cup_scene
    cam = geometry()
    cfg = loc.LocalizerConfig(target_tracking=True, occlusion_limit=0.4)
    core = loc.ObjectLocalizer(["cup"], cfg)
    core.set_target("cup")
    g0 = core.update(dets, depth, cam, 0.0).point
    rows, cols = loc.central_region(dets[0].box, cfg.central_fraction, depth.shape)
    k = CameraIntrinsics()
    u, v = cols.start + 2.0, rows.start + 2.0
    z = g0[2] - 0.05
    centre = np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])
    hand = None
    for radius in np.arange(0.005, 0.05, 0.001):          # a fingertip covering 26-40 %
        cand = [loc.HandSphere(centre, float(radius))]
        frac = loc.hand_mask(cam, cand, depth.shape)[rows, cols].mean()
        if 0.26 <= frac <= 0.4:
            hand = cand
            break
    assert hand is not None
    bad = depth.copy()
    bad[loc.hand_mask(cam, hand, depth.shape)] = 0.4         # the fingertip's depth, m
    res = core.update(dets, bad, cam, 0.1, hand)
    assert res.status == loc.DETECTED and res.hand_occluding
    assert 0.26 <= res.occluded_fraction <= 0.4
    assert np.linalg.norm(res.point - g0) < 0.015
    plain = loc.ObjectLocalizer(["cup"], cfg)
    plain.set_target("cup")
    assert np.linalg.norm(plain.update(dets, bad, cam, 0.0).point - g0) > 0.10


def test_tracking_holds_when_the_hand_covers_the_box_centre_even_inside_the_gate(cup_scene):
    """The fingers cover half the box centre and nudge the box by 8 px: the new point would pass
    the 4 cm gate, but an image that occluded is not used."""
    _, depth, dets, _ = cup_scene
    cam = geometry()
    cfg = loc.LocalizerConfig(target_tracking=True, occlusion_limit=0.25)
    core = loc.ObjectLocalizer(["cup"], cfg)
    core.set_target("cup")
    g0 = core.update(dets, depth, cam, 0.0).point
    rows, cols = loc.central_region(dets[0].box, cfg.central_fraction, depth.shape)
    k = CameraIntrinsics()
    u, v = 0.5 * (cols.start + cols.stop), float(rows.start)       # over the top edge
    z = g0[2] - 0.05
    centre = np.array([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])
    hand = None
    for radius in np.arange(0.005, 0.06, 0.001):
        cand = [loc.HandSphere(centre, float(radius))]
        if 0.4 <= loc.hand_mask(cam, cand, depth.shape)[rows, cols].mean() <= 0.6:
            hand = cand
            break
    assert hand is not None
    b = dets[0].box.copy()
    b[[1, 3]] -= 8.0
    nudged = [Detection(dets[0].class_id, "cup", dets[0].score, b)]
    res = core.update(nudged, depth, cam, 0.1, hand)
    assert res.status == loc.HELD and "hand covers" in res.message
    np.testing.assert_array_equal(res.point, g0)
    free = loc.ObjectLocalizer(["cup"], cfg)                        # the same image, no hand
    free.set_target("cup")
    free.update(dets, depth, cam, 0.0)
    moved = free.update(nudged, depth, cam, 0.1)
    assert moved.status == loc.DETECTED
    assert 0.004 < np.linalg.norm(moved.point - g0) < cfg.gate_distance


def test_tracking_gates_outliers_then_reacquires_a_moved_object(cup_scene):
    _, depth, dets, _ = cup_scene
    cam = geometry()
    cfg = loc.LocalizerConfig(target_tracking=True, gate_distance=0.04, reacquire_frames=5)
    core = loc.ObjectLocalizer(["cup"], cfg)
    core.set_target("cup")
    g0 = core.update(dets, depth, cam, 0.0).point
    # 5 cm farther: past the 4 cm gate, within association_distance (6 cm) of the chosen object
    far = depth + 0.05
    for i in range(1, 5):
        res = core.update(dets, far, cam, 0.1 * i)
        assert res.status == loc.HELD and "gate" in res.message
        np.testing.assert_array_equal(res.point, g0)
    res = core.update(dets, far, cam, 0.5)                     # 5th agreeing outlier
    assert res.status == loc.DETECTED and "re-acquired" in res.message
    assert np.linalg.norm(res.point - g0) > 0.04
    # a box farther from the chosen object than association_distance may be another of its
    # class: not taken for it (the grasp pipeline re-sweeps, restarting the localizer)
    res = core.update(dets, depth + 0.15, cam, 0.6)
    assert res.status == loc.HELD and "chosen 'cup' not in view" in res.message


def test_tracking_holds_while_the_object_is_hidden_by_the_hand(cup_scene):
    _, depth, dets, _ = cup_scene
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(target_tracking=True, hold_timeout=0.5))
    core.set_target("cup")
    g0 = core.update(dets, depth, cam, 0.0).point
    hand = hand_over(g0)
    res = core.update([], depth, cam, 3.0, hand)               # not detected, hand near: hold
    assert res.status == loc.HELD and "hand near" in res.message
    np.testing.assert_array_equal(res.point, g0)
    res = core.update([], depth, cam, 3.1)                     # no hand, unseen 3.1 s > 0.5 s
    assert res.status == loc.NOT_DETECTED and not res.has_point


def test_tracking_off_locks_the_point_when_the_hand_approaches(cup_scene):
    _, depth, dets, _ = cup_scene
    cam = geometry()
    core = loc.ObjectLocalizer(["cup"], loc.LocalizerConfig(target_tracking=False,
                                                            approach_distance=0.15))
    core.set_target("cup")
    first = core.update(dets, depth, cam, 0.0, [loc.HandSphere(np.array([0.3, 0.3, 0.5]), 0.05)])
    assert first.status == loc.DETECTED and not first.target_tracking
    g0 = first.point
    hand = hand_over(g0)
    bad_depth, bad_dets, _ = corrupt(depth, dets, hand)
    for t in (0.1, 0.2, 0.3):
        res = core.update(bad_dets, bad_depth, cam, t, hand)
        assert res.status == loc.LOCKED and res.held
        np.testing.assert_array_equal(res.point, g0)
    res = core.update(dets, depth + 0.2, cam, 0.4)             # stays locked, hand or not
    assert res.status == loc.LOCKED
    core.set_target("cup")                                      # a new request measures again
    assert core.update(dets, depth, cam, 0.5).status == loc.DETECTED


# ------------------------------------------------------------------------ the node's core
def test_object_stream_localizes_and_reports_missing_camera_and_bad_input(detector, cup_scene):
    rgb, depth, _, ref = cup_scene
    stream = ObjectStream(LocalizerParams(), detector=detector)
    assert stream.set_target("cup") == (True, "localizing 'cup'")
    cam = geometry()

    def undecodable():
        raise ValueError("unsupported colour encoding 'mono8'")

    frame = stream.process(undecodable, None, 0.0)       # no camera_info: nothing decoded
    assert frame.localization.status == loc.NO_CAMERA_INFO and frame.rgb is None
    assert frame.localization.class_name == "cup"
    frame = stream.process(undecodable, cam, 0.0)
    assert frame.localization.status == loc.BAD_INPUT and "mono8" in frame.localization.message
    frame = stream.process((rgb, depth[:100]), cam, 0.0)
    assert frame.localization.status == loc.BAD_INPUT and "differ" in frame.localization.message
    far = [loc.HandSphere(np.array([0.3, 0.3, 0.5]), 0.05)]
    frame = stream.process(lambda: (rgb, depth), cam, 0.1, hand=lambda: far)
    res = frame.localization
    assert res.status == loc.DETECTED and frame.detector_ms > 0 and frame.hand == far
    assert np.linalg.norm(res.point - ref) < WORST_TOL
    img = stream.debug_image(frame, cam)
    assert img.shape == rgb.shape and np.any(img != rgb)
    stream.set_target("")
    frame = stream.process((rgb, depth), cam, 0.2)
    assert frame.localization.status == loc.IDLE and frame.detector_ms == 0.0


def test_object_detection_message_of_a_localization():
    """nodes.ros_io.object_detection_to_msg: every field, NaN depth as 0, no point no box."""
    from std_msgs.msg import Header
    from vs_grasping.msg import ObjectDetection
    from vs_grasping.nodes.ros_io import object_detection_to_msg
    header = Header(frame_id="camera_rgb_optical_frame")
    msg = object_detection_to_msg(loc.Localization(loc.NO_CAMERA_INFO, "no camera_info received "
                                                   "yet", "cup", target_tracking=True), header)
    assert msg.status == ObjectDetection.NO_CAMERA_INFO and msg.class_name == "cup"
    assert msg.target_tracking and not msg.has_point and msg.depth == 0.0
    assert list(msg.bbox) == [0.0] * 4 and msg.header.frame_id == "camera_rgb_optical_frame"
    res = loc.Localization(loc.HELD, "holding", "cup", 0.75, np.array([1.0, 2.0, 3.0, 4.0]),
                           np.array([0.1, -0.2, 0.9]), 0.88, 321, held=True, hand_occluding=True,
                           occluded_fraction=0.4, point_age=0.3)
    msg = object_detection_to_msg(res, header, detector_ms=42.0)
    assert msg.status == ObjectDetection.HELD and msg.has_point and msg.held
    assert (msg.point.x, msg.point.y, msg.point.z) == (0.1, -0.2, 0.9)
    assert list(msg.bbox) == [1.0, 2.0, 3.0, 4.0] and msg.depth == 0.88
    assert msg.depth_pixels == 321 and msg.hand_occluding and msg.occluded_fraction == 0.4
    assert msg.point_age == 0.3 and msg.detector_ms == 42.0 and msg.score == 0.75
    for name in ("DETECTED", "HELD", "LOCKED", "IDLE", "NOT_DETECTED", "NO_VALID_DEPTH",
                 "UNKNOWN_CLASS", "NO_CAMERA_INFO", "BAD_INPUT"):          # one set of codes
        assert getattr(ObjectDetection, name) == getattr(loc, name)


# ------------------------------------------------------------------------ node image decoding
def test_image_messages_decode_through_ros_io():
    """nodes.ros_io's cv_bridge converters: rgb8 (row padding), bgr8, mono8, 32FC1 (either byte
    order), 16UC1 (mm, 0 = no reading); other encodings and short data raise ValueError."""
    from sensor_msgs.msg import Image
    from vs_grasping.nodes.ros_io import (depth_from_image, mono_from_image, numpy_to_image,
                                          rgb_from_image)
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), np.uint8)                   # step 12 > 9: row padding
    padded[:, :9] = rgb.reshape(2, 9)
    out = rgb_from_image(Image(height=2, width=3, encoding="rgb8", step=12, data=padded.tobytes()))
    np.testing.assert_array_equal(out, rgb)
    bgr = rgb_from_image(Image(height=2, width=3, encoding="bgr8", step=9,
                               data=rgb[:, :, ::-1].tobytes()))
    np.testing.assert_array_equal(bgr, rgb)
    grey = np.array([[0, 128, 255], [1, 2, 3]], np.uint8)
    mono = Image(height=2, width=3, encoding="mono8", step=3, data=grey.tobytes())
    np.testing.assert_array_equal(mono_from_image(mono), grey)
    np.testing.assert_array_equal(rgb_from_image(mono), np.dstack([grey] * 3))
    mm = np.array([[0, 1000], [1500, 65535]], np.uint16)
    d = depth_from_image(Image(height=2, width=2, encoding="16UC1", step=4, data=mm.tobytes()))
    assert d.dtype == np.float32 and np.isnan(d[0, 0])
    np.testing.assert_allclose(d[[0, 1, 1], [1, 0, 1]], [1.0, 1.5, 65.535], rtol=1e-6)
    be = np.array([[0.5, np.nan]], ">f4")
    d = depth_from_image(Image(height=1, width=2, encoding="32FC1", is_bigendian=1, step=8,
                               data=be.tobytes()))
    assert d[0, 0] == 0.5 and np.isnan(d[0, 1])
    metres = np.array([[1.25, 0.0], [np.nan, 2.5]], np.float32)
    d = depth_from_image(numpy_to_image(metres, "32FC1"))
    assert d[0, 0] == 1.25 and d[1, 1] == 2.5 and np.isnan(d[0, 1]) and np.isnan(d[1, 0])
    np.testing.assert_array_equal(rgb_from_image(numpy_to_image(rgb, "rgb8")), rgb)
    for bad in ("yuv422", "bayer_rggb8", "32FC1"):
        with pytest.raises(ValueError, match=bad):
            rgb_from_image(Image(height=1, width=1, encoding=bad, step=4, data=b"abcd"))
    for bad in ("rgb8", "mono8", "8UC1"):
        with pytest.raises(ValueError, match=bad):
            depth_from_image(Image(height=1, width=1, encoding=bad, step=3, data=b"abc"))
    with pytest.raises(ValueError, match="too short"):
        depth_from_image(Image(height=2, width=2, encoding="32FC1", step=8, data=b"x"))
    with pytest.raises(ValueError, match="too short"):
        rgb_from_image(Image(height=2, width=3, encoding="rgb8", step=8, data=b"\0" * 16))
