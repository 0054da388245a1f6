"""launch/sim_kinova.launch starts the same simulated robot as sim.launch (its bridge block is a
copy with the arm interface remapped under sim/): the same arguments with the same defaults, the
same bridge parameters, and remaps for every topic of the bridge's arm interface."""
import os
import xml.etree.ElementTree as ET

import vs_grasping

LAUNCH = os.path.join(vs_grasping.PACKAGE_ROOT, "launch")
ARM_ACTIONS = ("arm/follow_joint_trajectory", "arm/finger_positions")
ACTION_TOPICS = ("goal", "cancel", "status", "feedback", "result")


def parse(name):
    return ET.parse(os.path.join(LAUNCH, name)).getroot()


def bridge(root):
    nodes = [n for n in root.iter("node") if n.get("type") == "pybullet_bridge"]
    assert len(nodes) == 1
    return nodes[0]


def test_sim_kinova_has_sim_launchs_arguments_with_the_same_defaults():
    sim = {a.get("name"): a.get("default") for a in parse("sim.launch").iter("arg")}
    kinova = {a.get("name"): a.get("default") for a in parse("sim_kinova.launch").iter("arg")}
    missing = {k: v for k, v in sim.items() if kinova.get(k, object()) != v}
    assert not missing, "sim_kinova.launch lacks or changes sim.launch's args %s" % missing


def test_the_bridge_runs_with_the_same_parameters():
    def settings(node):
        return sorted((e.tag, tuple(sorted(e.attrib.items()))) for e in node
                      if e.tag in ("param", "rosparam"))
    sim, kinova = bridge(parse("sim.launch")), bridge(parse("sim_kinova.launch"))
    assert settings(sim) == settings(kinova)
    assert {k: v for k, v in sim.attrib.items()} == {k: v for k, v in kinova.attrib.items()}


def test_every_arm_topic_of_the_bridge_goes_under_sim():
    remaps = {r.get("from"): r.get("to") for r in bridge(parse("sim_kinova.launch")).iter("remap")}
    wanted = {"/joint_states": "/sim/joint_states",
              "arm/joint_velocity_command": "sim/arm/joint_velocity_command"}
    for action in ARM_ACTIONS:
        for topic in ACTION_TOPICS:
            wanted["%s/%s" % (action, topic)] = "sim/%s/%s" % (action, topic)
    assert remaps == wanted
