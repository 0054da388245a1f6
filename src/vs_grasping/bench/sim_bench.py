"""bench_sim: simulator speed on this machine, printed as one JSON object.

Keys (units in the names):
  renderer                   renderer used by the simulator (egl = Mesa llvmpipe through EGL; tiny)
  render_ms_640x480          mean time of one RGB + depth frame at 640x480 (ms)
  render_ms_320x240          same at 320x240 (ms)
  render_ms_640x480_tiny     same with PyBullet's TinyRenderer, for comparison (ms)
  physics_step_ms            one 1/240 s physics step with the arm moving and an object (ms)
  rtf_cameras_off            sim seconds per wall second: physics + joint states at 100 Hz
  rtf_cameras_on             same plus RGB-D at 640x480 / 15 Hz
The figures are for the ROS-free core; the bridge adds message serialisation on top.
Usage: rosrun vs_grasping bench_sim [--seconds S]
"""
import argparse
import json
import time

import numpy as np

from vs_grasping.robot.poses import load_named_poses
from vs_grasping.sim.simulator import SimConfig, Simulator


def time_render(sim, intrinsics, n=20):
    sim.render(intrinsics)                      # warm-up (shader compilation, texture upload)
    t0 = time.perf_counter()
    for _ in range(n):
        sim.render(intrinsics)
    return (time.perf_counter() - t0) / n * 1000.0


def run_loop(sim, seconds, camera_rate):
    """Wall time of `seconds` of sim time with joint states at 100 Hz and optional cameras."""
    dt = sim.config.time_step
    steps = int(round(seconds / dt))
    next_js = next_cam = sim.time
    sim.set_arm_velocity([0.2, -0.1, 0.1, 0.2, 0.2, 0.2])
    t0 = time.perf_counter()
    for _ in range(steps):
        if sim.time >= next_js:
            sim.joint_state()
            sim.set_arm_velocity([0.2, -0.1, 0.1, 0.2, 0.2, 0.2])
            next_js += 0.01
        if camera_rate and sim.time >= next_cam:
            sim.render()
            next_cam += 1.0 / camera_rate
        sim.step()
    return seconds / (time.perf_counter() - t0)


def measure(seconds=5.0):
    poses = load_named_poses()
    with Simulator(SimConfig()) as sim:
        sim.reset(poses["ready"])
        sim.spawn_object("water_bottle", 0.0, 0.1)
        k = sim.config.camera
        result = {"renderer": sim.renderer_name,
                  "render_ms_640x480": time_render(sim, k),
                  "render_ms_320x240": time_render(sim, k.scaled(320, 240))}
        sim.reset(poses["ready"])
        sim.set_arm_velocity([0.2, -0.1, 0.1, 0.2, 0.2, 0.2])
        t0 = time.perf_counter()
        for _ in range(480):
            sim.step()
        result["physics_step_ms"] = (time.perf_counter() - t0) / 480 * 1000.0
        sim.reset(poses["ready"])
        result["rtf_cameras_off"] = run_loop(sim, seconds, 0.0)
        sim.reset(poses["ready"])
        result["rtf_cameras_on"] = run_loop(sim, seconds, 15.0)
    with Simulator(SimConfig(renderer="tiny")) as sim:
        sim.spawn_object("water_bottle", 0.0, 0.1)
        result["render_ms_640x480_tiny"] = time_render(sim, sim.config.camera, n=5)
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in result.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description="Simulator speed benchmark (JSON on stdout).")
    parser.add_argument("--seconds", type=float, default=5.0, help="sim seconds per RTF run")
    args, _ = parser.parse_known_args(argv)
    print(json.dumps(measure(args.seconds)))
