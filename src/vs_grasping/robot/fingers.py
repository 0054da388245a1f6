"""The finger closure mapping of the KG-3 hand: command 0 (open) .. 100 (closed) <-> joint angles.

The same mapping drives the simulated fingers and the pregrasp's finger-sweep model, so what the
planner predicts is what the fingers do.
"""
import numpy as np

FINGER_MAX_CLOSURE = 1.51
"""rad, the proximal finger joint at closure command 100 (fully closed; the URDF's limit)."""
FINGER_TIP_RATIO = 0.4
"""The underactuated tip joint's angle as a fraction of the proximal joint's."""


def closure_to_angles(closure, max_closure=FINGER_MAX_CLOSURE, tip_ratio=FINGER_TIP_RATIO):
    """(proximal, tip) joint angles in rad for closure command(s) 0..100 (array-like)."""
    proximal = np.asarray(closure, dtype=float) / 100.0 * max_closure
    return proximal, tip_ratio * proximal


def angle_to_closure(proximal, max_closure=FINGER_MAX_CLOSURE):
    """Closure command(s) 0..100 of proximal joint angle(s) in rad, clipped to the range."""
    return np.clip(np.asarray(proximal, dtype=float) / max_closure * 100.0, 0.0, 100.0)
