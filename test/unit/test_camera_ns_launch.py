"""grasp_stack.launch camera_ns:=NS (issue 15): every node that reads the camera reads it under
NS (the localizer, the tag tracker, the OctoMap builder, the planner's intrinsics); the default
keeps `camera`. Expanded by roslaunch's own loader, no master."""
import sys

import roslaunch.config
import roslaunch.rlutil

CAMERA_READERS = {"object_localizer", "marker_tracker", "octomap_builder", "pregrasp_planner"}


def camera_remaps(monkeypatch, *args):
    monkeypatch.setattr(sys, "argv", ["test"] + list(args))
    files = roslaunch.rlutil.resolve_launch_arguments(["vs_grasping", "grasp_stack.launch"])
    config = roslaunch.config.load_config_default(files, None)
    return {n.name: dict(n.remap_args) for n in config.nodes
            if any(a.startswith("camera/") for a, _ in n.remap_args)}


def test_every_camera_reader_follows_camera_ns(monkeypatch):
    remaps = camera_remaps(monkeypatch, "camera_ns:=head_camera")
    assert set(remaps) == CAMERA_READERS
    for node, r in remaps.items():
        for source, target in r.items():
            if source.startswith("camera/"):
                assert target == "head_camera/" + source[len("camera/"):], (node, source)
    assert remaps["object_localizer"]["camera/depth_registered/image_raw"] == \
        "head_camera/depth_registered/image_raw"


def test_the_default_is_the_camera_namespace(monkeypatch):
    for r in camera_remaps(monkeypatch).values():
        assert all(a == b for a, b in r.items() if a.startswith("camera/"))


# --- camera_frame:=F: grasp_manager's, pregrasp_planner's and servo_node's ~camera_frame (the
# perception nodes take their images' header frame_id, so they need none)
FRAME_READERS = ("/grasp_manager/camera_frame", "/pregrasp_planner/camera_frame",
                 "/servo_node/camera_frame")


def launch_params(monkeypatch, launch, *args):
    monkeypatch.setattr(sys, "argv", ["test"] + list(args))
    files = roslaunch.rlutil.resolve_launch_arguments(["vs_grasping", launch])
    return {name: p.value for name, p in roslaunch.config.load_config_default(files, None)
            .params.items()}


def test_camera_frame_reaches_both_nodes_that_read_it(monkeypatch):
    params = launch_params(monkeypatch, "grasp_stack.launch",
                           "camera_frame:=head_rgb_optical_frame")
    assert [params.get(k) for k in FRAME_READERS] == ["head_rgb_optical_frame"] * 3


def test_the_default_camera_frame_is_the_urdfs_rgb_optical_frame(monkeypatch):
    params = launch_params(monkeypatch, "grasp_stack.launch")
    assert [params.get(k) for k in FRAME_READERS] == ["camera_rgb_optical_frame"] * 3


def test_the_real_robot_launch_passes_camera_frame_down(monkeypatch):
    params = launch_params(monkeypatch, "robot_kinova.launch", "camera:=none",
                           "camera_frame:=head_rgb_optical_frame")
    assert [params.get(k) for k in FRAME_READERS] == ["head_rgb_optical_frame"] * 3
