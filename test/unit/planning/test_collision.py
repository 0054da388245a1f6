"""Arm collision model (no ROS master): FK, conservative shapes, edges, agreement with PyBullet."""
import numpy as np
import pybullet
import pytest

from vs_grasping.planning.collision import (ArmCollisionChecker, BatchFk, CollisionConfig,
                                            segment_distance, shape_spheres)
from vs_grasping.robot.shapes import collision_shapes, shape_distance
from vs_grasping.planning.kinematics import ArmKinematics
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator

POSES = load_named_poses()
RES = 0.015
BOX_HALF = (0.04, 0.06, 0.10)
BOX_CENTRE = (0.45, -0.30, 0.84)


def solid_voxels(lo, hi, res=RES):
    """Centres of the voxels (grid aligned like OctoMap's keys) whose centre is inside lo..hi."""
    axes = [np.arange(np.floor(a / res) * res + res / 2, b, res) for a, b in zip(lo, hi)]
    g = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    return g[np.all((g >= lo) & (g <= hi), axis=1)]


def test_batch_fk_matches_kdl(urdf, kin):
    fk = BatchFk(urdf)
    rng = np.random.default_rng(3)
    q = np.array([kin.random_q(rng) for _ in range(20)])
    frames = fk.frames(q)
    for i in range(len(q)):
        for link in ("j2s6s300_link_2", "j2s6s300_link_6"):
            np.testing.assert_allclose(frames[link][i], kin.fk_frame(q[i], link), atol=1e-9)


def test_spheres_contain_every_collision_shape(urdf):
    rng = np.random.default_rng(0)
    for link, shapes in collision_shapes(urdf).items():
        for shape in shapes:
            centres, radii = shape_spheres(shape)
            pts = rng.uniform(-0.3, 0.3, (20000, 3))
            inside = pts[shape_distance(pts, shape) < 0]
            d = np.linalg.norm(inside[:, None, :] - centres[None], axis=2)
            assert np.all(np.any(d < radii[None], axis=1)), (link, shape.kind)


def test_segment_distance_against_brute_force():
    rng = np.random.default_rng(1)
    p1, q1, p2, q2 = (rng.normal(size=(50, 3)) for _ in range(4))
    s = np.linspace(0, 1, 201)
    for i in range(50):
        a = p1[i] + s[:, None] * (q1[i] - p1[i])
        b = p2[i] + s[:, None] * (q2[i] - p2[i])
        brute = np.min(np.linalg.norm(a[:, None] - b[None], axis=2))
        assert abs(segment_distance(p1[i:i + 1], q1[i:i + 1], p2[i:i + 1], q2[i:i + 1])[0]
                   - brute) < 5e-3


def test_named_poses_free_and_body_hits_detected(urdf):
    checker = ArmCollisionChecker(urdf)
    for name in ("resting", "ready"):
        assert checker.is_valid(POSES[name]), name
    # The hand pushed into the torso (box x -0.15..0.11, y +-0.15, z 0.3..1.0 m).
    kin = ArmKinematics(urdf, tip="hand_tool")
    res = kin.ik([0.05, -0.10, 0.80], seed=POSES["ready"], position_only=True, rng=0)
    assert res.success
    assert not checker.is_valid(res.q)


def test_edge_check_catches_an_obstacle_between_two_free_ends(urdf, kin):
    checker = ArmCollisionChecker(urdf)
    q0, q1 = np.array(POSES["resting"]), np.array(POSES["ready"])
    mid = checker.sphere_centres(0.5 * (q0 + q1))[0]
    ends = np.vstack([checker.sphere_centres(q0)[0], checker.sphere_centres(q1)[0]])
    far = np.argmax(np.min(np.linalg.norm(mid[:, None] - ends[None], axis=2), axis=1))
    checker.set_obstacles(mid[[far]], RES)    # one voxel on the arm half way, far from both ends
    assert checker.is_valid(q0) and checker.is_valid(q1)
    assert not checker.edge_valid(q0, q1)
    assert checker.edge_valid(q0, q0 + 0.01)
    checker.set_obstacles(np.zeros((0, 3)), RES)
    assert checker.edge_valid(q0, q1)


def test_agreement_with_pybullet_contacts(urdf, kin):
    """Random configurations with the hand over the table: our voxel check vs PyBullet's closest
    points (arm links vs table top and a box). No contact may be missed; a false alarm is only
    allowed within the model's padding (voxel half diagonal 1.3 cm + sphere bulge)."""
    sim = Simulator(SimConfig(), urdf_xml=urdf)
    try:
        c = sim.client
        box = c.createMultiBody(0, c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=BOX_HALF),
                                -1, BOX_CENTRE)
        t = sim.config.table
        table = solid_voxels([t.near_edge_x, t.centre_y - t.width / 2, t.height - t.thickness],
                             [t.near_edge_x + t.depth, t.centre_y + t.width / 2, t.height])
        boxv = solid_voxels(np.subtract(BOX_CENTRE, BOX_HALF), np.add(BOX_CENTRE, BOX_HALF))
        checker = ArmCollisionChecker(urdf, CollisionConfig(margin=0.0, check_self=False,
                                                            check_body=False))
        checker.set_obstacles(np.vstack([table, boxv]), RES)
        links = [i for n, i in sim.link_index.items()
                 if (n.startswith("j2s6s300_link_") and n != "j2s6s300_link_base")
                 or n.startswith("wrist_tag")]
        rng = np.random.default_rng(7)
        ours, dist = [], []
        while len(ours) < 250:
            q = kin.random_q(rng)
            p = kin.fk(q)[:3, 3]
            if not (0.3 < p[0] < 0.9 and -0.6 < p[1] < 0.2 and 0.6 < p[2] < 1.0):
                continue
            sim.reset(q)
            d = 1.0
            for body in (sim.bodies["table"], box):
                for link in links:
                    pts = c.getClosestPoints(sim.robot, body, 0.2, linkIndexA=link, linkIndexB=-1)
                    d = min([d] + [x[8] for x in pts])
            ours.append(not checker.is_valid(q))
            dist.append(d)
        ours, dist = np.array(ours), np.array(dist)
        truth = dist <= 0.0
        agreement = float(np.mean(ours == truth))
        print("collision agreement with PyBullet: %.3f (%d configs, %d in contact, %d false "
              "alarms, max false-alarm clearance %.4f m)" % (agreement, len(ours), truth.sum(),
                                                              np.sum(ours & ~truth),
                                                              dist[ours & ~truth].max(initial=0)))
        assert truth.sum() > 50 and (~truth).sum() > 50     # both classes sampled
        assert not np.any(truth & ~ours), "missed contacts at %s" % dist[truth & ~ours]
        assert np.all(dist[ours & ~truth] < 0.03)
        assert agreement >= 0.88
    finally:
        sim.close()


def test_edge_samples_bound_the_arm_motion(urdf, kin):
    """Between neighbouring edge samples no sphere moves more than edge_step (lever-arm bound)."""
    checker = ArmCollisionChecker(urdf)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(30):
        q0 = kin.random_q(rng)
        q1 = q0 + rng.uniform(-1.0, 1.0, 6)
        configs = checker.edge_configs(q0, q1)
        # finer sub-samples between the checked ones
        fine = np.linspace(0, 1, 9)[:, None]
        for a, b in zip(configs[:-1], configs[1:]):
            c = checker.sphere_centres(a + fine * (b - a))
            worst = max(worst, float(np.max(np.linalg.norm(c - c[0], axis=2))))
    assert worst <= checker.config.edge_step + 1e-9
    assert worst > 0.25 * checker.config.edge_step      # the bound is not absurdly loose


def scene_checker(urdf):
    """Checker with the table top and a box as voxels (OctoMap grid)."""
    t = SimConfig().table
    table = solid_voxels([t.near_edge_x, t.centre_y - t.width / 2, t.height - 0.03],
                         [t.near_edge_x + t.depth, t.centre_y + t.width / 2, t.height])
    boxv = solid_voxels(np.subtract(BOX_CENTRE, BOX_HALF), np.add(BOX_CENTRE, BOX_HALF))
    checker = ArmCollisionChecker(urdf)
    checker.set_obstacles(np.vstack([table, boxv]), RES)
    return checker


def random_edges(kin, n, seed, reach=1.2):
    rng = np.random.default_rng(seed)
    q0 = np.array([kin.random_q(rng) for _ in range(n)])
    q1 = np.clip(q0 + rng.uniform(-reach, reach, q0.shape), kin.lower, kin.upper)
    return q0, q1


def test_batched_edge_checks_answer_like_checking_every_configuration(urdf, kin):
    """edges_valid / edge_valid / path_valid skip configurations their neighbours' clearance
    certifies: the answers must be those of checking every edge configuration."""
    checker = scene_checker(urdf)
    q0, q1 = random_edges(kin, 150, seed=2)
    brute = np.array([checker.valid_batch(checker.edge_configs(a, b)).all()
                      for a, b in zip(q0, q1)])
    assert 20 < brute.sum() < len(brute) - 20          # both kinds sampled
    np.testing.assert_array_equal(checker.edges_valid(q0, q1), brute)
    np.testing.assert_array_equal([checker.edge_valid(a, b) for a, b in zip(q0, q1)], brute)
    for k in range(0, 120, 3):                          # 3-waypoint paths
        path = np.array([q0[k], q1[k], q1[k + 1]])
        want = brute[k] and checker.valid_batch(checker.edge_configs(q1[k], q1[k + 1])).all()
        assert checker.path_valid(path) == want
    # the joint-step rule of an explicit resolution too
    for a, b in zip(q0[:30], q1[:30]):
        assert checker.edge_valid(a, b, 0.05) == checker.valid_batch(
            checker.edge_configs(a, b, 0.05)).all()
    # fewer configurations checked than a brute-force pass
    n0 = checker.n_checks
    checker.edges_valid(q0, q1)
    assert checker.n_checks - n0 < sum(len(checker.edge_configs(a, b)) for a, b in zip(q0, q1))


def test_clearance_is_a_sound_lower_bound(urdf, kin):
    """evaluate's clearance in metres: moving every sphere by less keeps a configuration valid;
    in edge steps: the configurations that many steps along the edge are valid."""
    checker = scene_checker(urdf)
    q0, q1 = random_edges(kin, 200, seed=4, reach=0.6)
    ok, clear = checker.evaluate(q0, slack=True)
    np.testing.assert_array_equal(ok, checker.valid_batch(q0))
    assert np.all(clear[~ok] < 0) and np.all(clear[ok] >= 0)
    steps = np.array([len(checker.edge_configs(a, b)) - 1 for a, b in zip(q0, q1)])
    motion = np.abs(q1 - q0) / steps[:, None]
    ok2, reach = checker.evaluate(q0, slack=True, motion=motion)
    np.testing.assert_array_equal(ok2, ok)
    certified = 0
    for a, b, n, r in zip(q0[ok], q1[ok], steps[ok], reach[ok]):
        m = min(int(np.ceil(r)) - 1, n)                 # the configurations r certifies
        if m >= 1:
            configs = checker.edge_configs(a, b)[1:m + 1]
            assert checker.valid_batch(configs).all()
            certified += m
    assert certified > 100                              # the bound is not vacuous


def test_sphere_lever_arms_bound_each_sphere_motion(urdf, kin):
    checker = ArmCollisionChecker(urdf)
    rng = np.random.default_rng(6)
    for _ in range(40):
        q0 = kin.random_q(rng)
        dq = rng.uniform(-0.05, 0.05, 6)
        fine = q0 + np.linspace(0, 1, 11)[:, None] * dq
        c = checker.sphere_centres(fine)
        moved = np.linalg.norm(c - c[0], axis=2).max(axis=0)       # (S,)
        bound = np.abs(dq) @ checker.sphere_lever_arms
        assert np.all(moved <= bound + 1e-12)
    assert np.all(checker.sphere_lever_arms.max(axis=0) <= checker.lever_arms.max() + 1e-12)


def test_voxels_where_the_arm_is_are_left_out_and_the_rest_kept(urdf, kin):
    checker = ArmCollisionChecker(urdf)
    q = POSES["ready"]
    hand = kin.fk(q)[:3, 3]
    on_hand = solid_voxels(hand - 0.03, hand + 0.03)
    far = solid_voxels(np.array([0.9, 0.3, 0.6]), np.array([1.0, 0.4, 0.7]))
    occ = np.vstack([on_hand, far])
    checker.set_obstacles(occ, RES)
    assert not checker.is_valid(q)
    keep = checker.voxels_away_from(q, occ, RES)
    assert not keep[:len(on_hand)].any() and keep[len(on_hand):].all()
    checker.set_obstacles(occ[keep], RES)
    assert checker.is_valid(q)
    assert checker.voxels_away_from(q, np.zeros((0, 3)), RES).shape == (0,)
