"""Wrist poses for the arm-to-camera calibration (ROS-free): joint configurations around a seed
pose, each collision-free (the selector's checker: the robot itself, and the map when it holds
one), with the hand at least `min_hand_height` above base_link's floor (clear of the table) and a
whole wrist tag plate facing the camera at the fixed head pan (PregraspSelector.tag_visibility,
the pregrasp choice's own check), then spread: greedily the candidate whose hand orientation is
farthest from those already taken (robot.arm_calibration needs rotations about several axes).

Joint values in rad, lengths in m. Seeded: the same arguments give the same poses.
"""
from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class CalibrationPlan:
    """poses: the joint configurations (rad), in visiting order; rejected: draws by reason;
    message: a summary."""
    poses: List[np.ndarray] = field(default_factory=list)
    rejected: Dict[str, int] = field(default_factory=dict)
    message: str = ""


def plan_calibration_poses(selector, seed_q, count, head_pan, min_hand_height, spread=0.5,
                           draws=600, rng_seed=0):
    """CalibrationPlan of up to `count` poses (see the module doc). selector: a
    planning.pregrasp.PregraspSelector (its kin, checker, tag_visibility); seed_q (6,): rad;
    spread: rad, uniform joint offsets around seed_q; draws: candidates tried."""
    rng = np.random.default_rng(rng_seed)
    kin = selector.kin
    seed_q = np.asarray(seed_q, float)
    rejected: Dict[str, int] = {}
    accepted, rotations = [], []

    def reject(why):
        rejected[why] = rejected.get(why, 0) + 1

    for _ in range(draws):
        q = seed_q + rng.uniform(-spread, spread, len(seed_q))
        if not kin.within_limits(q):
            reject("joint_limits")
            continue
        hand = kin.fk(q)
        if hand[2, 3] < min_hand_height:
            reject("hand_low")
            continue
        if selector.checker is not None and not selector.checker.is_valid(q):
            reject("collision")
            continue
        if selector.tag_visibility(q, head_pan)[0] < 0:
            reject("tag_not_visible")
            continue
        accepted.append(q)
        rotations.append(Rotation.from_matrix(hand[:3, :3]))
    if not accepted:
        return CalibrationPlan([], rejected, "no pose qualifies among %d draws (%s)"
                               % (draws, _reasons(rejected)))
    # farthest-point order on the hand's orientation: well-spread rotations first
    chosen = [0]
    gap = np.array([(r.inv() * rotations[0]).magnitude() for r in rotations])
    while len(chosen) < min(count, len(accepted)):
        nxt = int(np.argmax(gap))
        chosen.append(nxt)
        gap = np.minimum(gap, [(r.inv() * rotations[nxt]).magnitude() for r in rotations])
    poses = [accepted[i] for i in chosen]
    return CalibrationPlan(poses, rejected, "%d poses of %d qualifying (%d draws; %s)"
                           % (len(poses), len(accepted), draws, _reasons(rejected) or "none "
                              "rejected"))


def _reasons(rejected):
    return ", ".join("%s: %d" % kv for kv in sorted(rejected.items()))
