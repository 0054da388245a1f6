"""scene_loader: place a scenario's first trial (target + distractors) on the simulated table.

Used by sim_grasp.launch's `scenario` arg, so `roslaunch ... scenario:=FILE` opens on a scene
ready for `rosservice call /grasp_object`. Simulator only: sim/reset builds the trial's table
(height, size; objects removed), sim/spawn_object places the objects; exits when done.
Parameters: ~scenario (path of a scenario YAML, or a name under config/scenarios/),
~trial (index of the trial to place, default 0); ~diagnostics/* (DiagnosticsParams, s).
/diagnostics: "scene_loader: scene" (placing, placed N objects OK, or the failure ERROR), sent
once more just before the node exits.
"""
import time

import rospy

from vs_grasping import diagnostics as diag
from vs_grasping.nodes.diagnostics_ros import NodeDiagnostics, read_diagnostics_params

from vs_grasping.bench.scenario import load_scenario, resolve_scenario
from vs_grasping.srv import ResetSim, SpawnObject


def main():
    rospy.init_node("scene_loader")
    state = diag.Report(diag.OK, "starting")
    try:
        health = NodeDiagnostics(read_diagnostics_params())
        health.add("scene", lambda: state)
    except ValueError as e:
        rospy.logfatal("scene_loader: %s" % e)
        raise SystemExit(2)

    def finish(level, message, rc):
        state.level, state.message = level, message
        health.updater.force_update()
        time.sleep(0.3)                 # let the last status leave before the process ends
        if rc:
            raise SystemExit(rc)
    try:
        scenario = load_scenario(resolve_scenario(rospy.get_param("~scenario")))
        index = int(rospy.get_param("~trial", 0))
        if not 0 <= index < len(scenario.trials):
            raise ValueError("~trial %d: the scenario has %d trials" % (index,
                                                                       len(scenario.trials)))
    except (ValueError, KeyError, OSError) as e:
        rospy.logfatal("scene_loader: %s" % e)
        finish(diag.ERROR, str(e), 2)
    state.message = "placing trial %d" % index
    trial = scenario.trials[index]
    rospy.wait_for_service("sim/reset", timeout=120.0)
    rospy.wait_for_service("sim/spawn_object", timeout=120.0)
    reply = rospy.ServiceProxy("sim/reset", ResetSim)(
        arm_pose="", arm_positions=[], remove_objects=True, table_height=trial.table_height,
        table_width=trial.table_size[0], table_depth=trial.table_size[1])
    if reply.status.code != 0:
        rospy.logerr("scene_loader: sim/reset: %s", reply.status.message)
        finish(diag.ERROR, "sim/reset: %s" % reply.status.message, 1)
    rospy.loginfo("scene_loader: %s", reply.status.message)
    spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
    placements = [(trial.object, trial.position, trial.yaw, "")] + [
        (d.object, d.position, d.yaw, "distractor_%d" % i)
        for i, d in enumerate(trial.distractors)]
    for object_id, (x, y), yaw, name in placements:
        reply = spawn(object_id=object_id, name=name, x=x, y=y, yaw=yaw)
        if reply.status.code != 0:
            rospy.logerr("scene_loader: %s at (%.3f, %.3f): %s", object_id, x, y,
                         reply.status.message)
            finish(diag.ERROR, "%s: %s" % (object_id, reply.status.message), 1)
        rospy.loginfo("scene_loader: placed %s at grid (%.3f, %.3f) m, yaw %.2f rad",
                      object_id, x, y, yaw)
    finish(diag.OK, "placed %d object(s) of trial %d" % (len(placements), index), 0)
