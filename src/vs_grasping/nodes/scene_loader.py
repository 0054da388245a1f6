"""scene_loader: place a scenario's first trial (target + distractors) on the simulated table.

Used by sim_grasp.launch's `scenario` arg, so `roslaunch ... scenario:=FILE` opens on a scene
ready for `rosservice call /grasp_object`. Simulator only (sim/spawn_object); exits when done.
Parameters: ~scenario (path of a scenario YAML, or a name under config/scenarios/),
~trial (index of the trial to place, default 0).
"""
import rospy

from vs_grasping.bench.scenario import load_scenario, resolve_scenario
from vs_grasping.srv import SpawnObject


def main():
    rospy.init_node("scene_loader")
    try:
        scenario = load_scenario(resolve_scenario(rospy.get_param("~scenario")))
        index = int(rospy.get_param("~trial", 0))
        if not 0 <= index < len(scenario.trials):
            raise ValueError("~trial %d: the scenario has %d trials" % (index,
                                                                       len(scenario.trials)))
    except (ValueError, KeyError, OSError) as e:
        rospy.logfatal("scene_loader: %s" % e)
        raise SystemExit(2)
    trial = scenario.trials[index]
    rospy.wait_for_service("sim/spawn_object", timeout=120.0)
    spawn = rospy.ServiceProxy("sim/spawn_object", SpawnObject)
    placements = [(trial.object, trial.position, trial.yaw, "")] + [
        (d.object, d.position, d.yaw, "distractor_%d" % i)
        for i, d in enumerate(trial.distractors)]
    for object_id, (x, y), yaw, name in placements:
        reply = spawn(object_id=object_id, name=name, x=x, y=y, yaw=yaw)
        if reply.status.code != 0:
            rospy.logerr("scene_loader: %s at (%.3f, %.3f): %s", object_id, x, y,
                         reply.status.message)
            raise SystemExit(1)
        rospy.loginfo("scene_loader: placed %s at grid (%.3f, %.3f) m, yaw %.2f rad",
                      object_id, x, y, yaw)
