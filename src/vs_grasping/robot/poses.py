"""Named arm poses (config/arm_poses.yaml): joint positions j1..j6 in rad."""
import os

import yaml

from vs_grasping import PACKAGE_ROOT

DEFAULT_POSES_FILE = os.path.join(PACKAGE_ROOT, "config", "arm_poses.yaml")


def load_named_poses(path=DEFAULT_POSES_FILE):
    """{name: [6 floats, rad]}; raises ValueError naming a malformed entry."""
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    poses = data.get("poses")
    if not isinstance(poses, dict) or not poses:
        raise ValueError("%s: expected a non-empty 'poses' mapping" % path)
    out = {}
    for name, q in poses.items():
        if not isinstance(q, list) or len(q) != 6 or not all(isinstance(v, (int, float)) for v in q):
            raise ValueError("%s: pose '%s' must be a list of 6 numbers (rad)" % (path, name))
        out[name] = [float(v) for v in q]
    return out
