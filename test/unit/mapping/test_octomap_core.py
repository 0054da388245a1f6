"""OctoMap core (no ROS master): ray casting clears free space, self filter, exclusions, .bt."""
import numpy as np
import pytest

from vs_grasping.mapping.octomap_core import OctomapConfig, OctomapCore, depth_to_points
from vs_grasping.robot.shapes import shape_distance
from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator

POSES = load_named_poses()


@pytest.fixture(scope="module")
def sim(urdf):
    s = Simulator(SimConfig(), urdf_xml=urdf)
    yield s
    s.close()


def link_poses(sim, core):
    poses = {n: sim.link_pose(n) for n in core.shapes if n in sim.link_index}
    poses["base_link"] = np.eye(4)
    return poses


def synthetic_wall(distance=1.0):
    """A 64x48 depth image of a fronto-parallel wall `distance` m ahead; camera at the origin
    looking along base +x (optical z = base x)."""
    k = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    cam = np.eye(4)
    cam[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])   # optical -> base
    cam[:3, 3] = [0.0, 0.0, 1.0]
    return np.full((48, 64), distance, np.float32), k, cam


def test_back_projection_puts_pixels_on_the_wall():
    depth, k, cam = synthetic_wall(1.2)
    pts = depth_to_points(depth, k, cam)
    assert pts.shape == (48 * 64, 3)
    np.testing.assert_allclose(pts[:, 0], 1.2, atol=1e-6)
    depth[0, 0] = np.nan
    assert len(depth_to_points(depth, k, cam)) == 48 * 64 - 1


def test_back_projection_undistorts_a_real_cameras_pixels():
    """With camera_info's D, each valid pixel's point projects back (through the distortion) onto
    that pixel; zero D is the plain pinhole."""
    import cv2
    depth, k, _ = synthetic_wall(1.5)
    dist = np.array([-0.25, 0.08, 0.001, -0.002, 0.0])     # a wide-angle RGB-D lens (plumb_bob)
    pts = depth_to_points(depth, k, np.eye(4), dist=dist)   # optical frame
    np.testing.assert_allclose(pts[:, 2], 1.5)
    pix, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), k, dist)
    vv, uu = np.mgrid[0:48, 0:64]
    np.testing.assert_allclose(pix[:, 0, :], np.stack([uu.ravel(), vv.ravel()], 1), atol=1e-3)
    pinhole = depth_to_points(depth, k, np.eye(4))
    np.testing.assert_allclose(depth_to_points(depth, k, np.eye(4), dist=np.zeros(5)), pinhole)
    corner = np.abs(pts[0, :2] - pinhole[0, :2]).max()
    assert corner > 0.05                                     # barrel distortion: 5+ cm at 1.5 m
    strided = depth_to_points(depth, k, np.eye(4), stride=4, dist=dist)
    np.testing.assert_allclose(strided, pts.reshape(48, 64, 3)[::4, ::4].reshape(-1, 3))


def test_ray_casting_marks_end_occupied_and_clears_the_way():
    core = OctomapCore(OctomapConfig(resolution=0.02))
    depth, k, cam = synthetic_wall(1.0)
    core.integrate_depth(depth, k, cam)
    assert core.is_occupied([1.0, 0.0, 1.0])
    assert core.is_free([0.5, 0.0, 1.0])
    # The wall moves back: the old wall voxel is seen through and becomes free.
    for _ in range(4):
        core.integrate_depth(synthetic_wall(1.5)[0], k, cam)
    assert core.is_free([1.0, 0.0, 1.0])
    assert core.is_occupied([1.5, 0.0, 1.0])


def test_occupied_centres_are_the_trees_occupied_leaves():
    """occupied_centres checks only the voxels rays ended in; it must give what walking every
    leaf gives (extractPointCloud), also after free space carved away an old surface."""
    core = OctomapCore(OctomapConfig(resolution=0.02))
    depth, k, cam = synthetic_wall(1.0)
    core.integrate_depth(depth, k, cam)
    for _ in range(4):                       # the wall moves back: its old voxels turn free
        core.integrate_depth(synthetic_wall(1.5)[0], k, cam)
    core.insert_points([[0.8, 0.3, 1.2], [0.7, -0.2, 0.9]], cam[:3, 3])
    walked, _ = core.tree.extractPointCloud()
    walked = np.asarray(walked, float).reshape(-1, 3)
    checked = core.occupied_centres()
    assert len(checked) == len(walked) > 100
    key = lambda p: set(map(tuple, np.round(np.asarray(p) / 0.02 - 0.5).astype(int)))  # noqa: E731
    assert key(checked) == key(walked)
    assert not core.is_occupied([1.0, 0.0, 1.0]) and core.is_occupied([1.5, 0.0, 1.0])


def test_exclusion_sphere_hides_the_target(tmp_path):
    core = OctomapCore(OctomapConfig(resolution=0.02))
    depth, k, cam = synthetic_wall(1.0)
    core.integrate_depth(depth, k, cam)
    n_all = len(core.occupied_centres())
    core.exclude_sphere([1.0, 0.0, 1.0], 0.1)
    occ = core.occupied_centres()
    assert len(occ) < n_all
    assert np.min(np.linalg.norm(occ - [1.0, 0.0, 1.0], axis=1)) >= 0.1 - 1e-9
    path = tmp_path / "scene.bt"
    core.save(str(path))
    other = OctomapCore(OctomapConfig(resolution=0.02))
    other.load(str(path))
    assert len(other.occupied_centres()) == n_all
    assert path.stat().st_size > 100


def test_arm_in_view_is_filtered_out_table_kept(sim, urdf):
    """Arm at the ready pose, in front of the camera: without the self filter its links show up
    in the map, with it they do not; the table is mapped either way."""
    sim.reset(POSES["ready"])
    sim.set_head_pan(-0.6)
    sim.run(1.0)
    _, depth, _ = sim.render()
    k, cam = sim.config.camera.matrix(), sim.camera_pose()
    filtered = OctomapCore(OctomapConfig(), urdf_xml=urdf)
    stats = filtered.integrate_depth(depth, k, cam, link_poses(sim, filtered))
    raw = OctomapCore(OctomapConfig(), urdf_xml=urdf)
    raw.integrate_depth(depth, k, cam)
    assert stats.points_body > 10, "arm not in view (voxels dropped): %s" % stats
    arm = [(shape, sim.link_pose(name)) for name, shapes in filtered.shapes.items()
           if name.startswith(("j2s6s300_link_", "wrist_tag")) for shape in shapes]
    for core, expect in ((raw, True), (filtered, False)):
        occ = core.occupied_centres()
        near = sum(int(np.sum(shape_distance(occ, shape, pose) < 0.015)) for shape, pose in arm)
        assert (near > 20) == expect, near
        assert np.sum(np.abs(occ[:, 2] - 0.7325) < 0.016) > 1000
