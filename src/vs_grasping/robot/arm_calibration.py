"""Eye-to-hand calibration of the arm against the head camera (ROS-free): where the arm's root
really is, seen from the camera, from wrist-tag observations at known joint angles.

The same camera sees the wrist's tag bundle while the joints are known: at each pose i the arm's
forward kinematics (joint angles only, no mount) give A_i = arm_root_T_tag_link, the tracker
gives O_i = camera_T_tag (the bundle's pose in the optical frame). With X = camera_T_arm_root
(unknown: arm mount and camera mount errors together) and Y = tag_link_T_tag (the plate's
mounting, known from the URDF but solved too, so a re-glued plate does not bias X):

    O_i = X A_i Y

1. initial X, Y: OpenCV's `calibrateHandEye` (Park; eye-to-hand: the gripper's inverse poses in,
   arm_root_T_camera out), which needs rotations about at least two different axes;
2. refinement: scipy's `least_squares` over the 12 parameters of X and Y, residual per pose the
   position error (m) and the rotation error (rad) times `rotation_weight` (m/rad), robust loss;
3. outlier poses (a tag pose estimate that flipped, a stale measurement) dropped: a position
   residual above max(`outlier_factor` x median, `outlier_floor`) rejects the worst pose, and
   the fit is repeated until none is above (at least `min_poses` kept).

What is observable: X is one rigid transform. An arm-mount error and a camera-mount error both
move it, so one set of poses cannot tell them apart; the result is reported as the arm mount
error that explains X with the believed camera (`mount_error`), i.e. everything folded into the
arm. (Separating them needs another reference, e.g. the table plane for the camera's tilt.)

Frames: homogeneous 4x4 numpy matrices, m. Pose strings "x y z roll pitch yaw" (m, rad) follow
the URDF's rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) as `arm_mount_error` does.
"""
from dataclasses import dataclass, field
from typing import List, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

SUCCESS = 0
NOT_ENOUGH_POSES = -1     # fewer usable poses than min_poses
DEGENERATE = -2           # the poses' rotations do not span two axes: X is not observable
INVALID_INPUT = -3        # shapes, non-finite numbers

STATUS_NAMES = {SUCCESS: "SUCCESS", NOT_ENOUGH_POSES: "NOT_ENOUGH_POSES",
                DEGENERATE: "DEGENERATE", INVALID_INPUT: "INVALID_INPUT"}


@dataclass
class ArmCalibrationConfig:
    """min_poses: poses the solution needs after outlier rejection. rotation_weight: m/rad, how
    a rotation residual counts against a position one. outlier_factor, outlier_floor (m): a pose
    whose position residual exceeds max(factor x median, floor) is rejected. min_rotation_spread:
    rad, the smallest rotation between two poses about a second axis (degenerate below)."""
    min_poses: int = 6
    rotation_weight: float = 0.1
    outlier_factor: float = 4.0
    outlier_floor: float = 0.005
    min_rotation_spread: float = 0.2

    def validate(self):
        if self.min_poses < 3:
            raise ValueError("min_poses must be >= 3 (the hand-eye problem needs three poses)")
        for name in ("rotation_weight", "outlier_factor", "outlier_floor", "min_rotation_spread"):
            if not getattr(self, name) > 0.0:
                raise ValueError("%s must be > 0" % name)
        return self


@dataclass
class ArmCalibration:
    """code / message: SUCCESS or why not. camera_T_arm_root, tag_link_T_tag: the solution
    (None unless SUCCESS). residual_mm, residual_deg: per pose used (in `used` order); used,
    rejected: indices into the input poses."""
    code: int
    message: str
    camera_T_arm_root: np.ndarray = None
    tag_link_T_tag: np.ndarray = None
    residual_mm: List[float] = field(default_factory=list)
    residual_deg: List[float] = field(default_factory=list)
    used: List[int] = field(default_factory=list)
    rejected: List[int] = field(default_factory=list)

    @property
    def success(self):
        return self.code == SUCCESS


def transform(rotvec, translation):
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    t[:3, 3] = translation
    return t


def pose6_from_matrix(t):
    """[x, y, z, roll, pitch, yaw] (m, rad; URDF rpy) of a 4x4 transform."""
    return list(np.r_[t[:3, 3], Rotation.from_matrix(t[:3, :3]).as_euler("xyz")])


def matrix_from_pose6(pose):
    p = np.asarray(pose, float).reshape(6)
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", p[3:]).as_matrix()
    t[:3, 3] = p[:3]
    return t


def _inverse(t):
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def average_pose(poses):
    """The median position and the mean rotation of 4x4 poses."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_matrix([p[:3, :3] for p in poses]).mean().as_matrix()
    out[:3, 3] = np.median([p[:3, 3] for p in poses], axis=0)
    return out


def _pose_errors(x_t, y_t, arm, observed):
    """(position errors (N, 3) m, rotation errors as rotation vectors (N, 3) rad) of O_i
    against X A_i Y."""
    pred = np.einsum("ij,njk,kl->nil", x_t, arm, y_t)
    rel = np.einsum("nji,njk->nik", pred[:, :3, :3], observed[:, :3, :3])
    return pred[:, :3, 3] - observed[:, :3, 3], Rotation.from_matrix(rel).as_rotvec()


def _residuals(x_t, y_t, arm, observed):
    """(position errors (N,) m, rotation errors (N,) rad) of O_i against X A_i Y."""
    dp, dr = _pose_errors(x_t, y_t, arm, observed)
    return np.linalg.norm(dp, axis=1), np.linalg.norm(dr, axis=1)


def _rotation_spread(arm):
    """rad: how far the poses' rotations reach about a second axis (0 when all rotations
    between poses share one axis, or there are none)."""
    r0 = arm[0, :3, :3]
    vecs = [Rotation.from_matrix(r0.T @ a[:3, :3]).as_rotvec() for a in arm[1:]]
    vecs = [v for v in vecs if np.linalg.norm(v) > 1e-6]
    if len(vecs) < 2:
        return 0.0
    s = np.linalg.svd(np.array(vecs), compute_uv=False)
    return float(s[1] / np.sqrt(len(vecs)))


def _initial(arm, observed):
    """(X, Y) from OpenCV's hand-eye solver, eye-to-hand form."""
    import cv2
    inv = [_inverse(a) for a in arm]          # arm_root -> tag link, as "base2gripper"
    r_cam_base, t_cam_base = cv2.calibrateHandEye(
        [t[:3, :3] for t in inv], [t[:3, 3] for t in inv],
        [o[:3, :3] for o in observed], [o[:3, 3] for o in observed],
        method=cv2.CALIB_HAND_EYE_PARK)
    root_T_cam = np.eye(4)
    root_T_cam[:3, :3], root_T_cam[:3, 3] = r_cam_base, np.ravel(t_cam_base)
    x_t = _inverse(root_T_cam)
    # Y: X^-1 O_i per pose, averaged
    return x_t, average_pose([_inverse(x_t @ a) @ o for a, o in zip(arm, observed)])


def _refine(x_t, y_t, arm, observed, weight):
    from scipy.optimize import least_squares

    def unpack(v):
        return transform(v[0:3], v[3:6]), transform(v[6:9], v[9:12])

    def fun(v):
        dp, dr = _pose_errors(*unpack(v), arm, observed)
        return np.r_[dp.ravel(), dr.ravel() * weight]

    v0 = np.r_[Rotation.from_matrix(x_t[:3, :3]).as_rotvec(), x_t[:3, 3],
               Rotation.from_matrix(y_t[:3, :3]).as_rotvec(), y_t[:3, 3]]
    # soft_l1 with a 2 mm scale: a pose off by centimetres weighs little before it is rejected
    sol = least_squares(fun, v0, loss="soft_l1", f_scale=0.002, x_scale="jac")
    return unpack(sol.x)


def solve_arm_calibration(arm_T_tag_link: Sequence, camera_T_tag: Sequence,
                          config: ArmCalibrationConfig = None) -> ArmCalibration:
    """The calibration from N pose pairs (see the module doc): arm_T_tag_link[i] (4x4, forward
    kinematics of the arm's root to the tag's link at pose i's joints) and camera_T_tag[i]
    (4x4, the tag bundle observed in the camera's optical frame)."""
    cfg = (config or ArmCalibrationConfig()).validate()
    try:
        arm = np.asarray(arm_T_tag_link, float).reshape(-1, 4, 4)
        observed = np.asarray(camera_T_tag, float).reshape(-1, 4, 4)
    except ValueError as e:
        return ArmCalibration(INVALID_INPUT, "poses must be 4x4 matrices: %s" % e)
    if len(arm) != len(observed):
        return ArmCalibration(INVALID_INPUT, "%d arm poses but %d tag observations"
                              % (len(arm), len(observed)))
    if not (np.all(np.isfinite(arm)) and np.all(np.isfinite(observed))):
        return ArmCalibration(INVALID_INPUT, "a pose is not finite")
    if len(arm) < cfg.min_poses:
        return ArmCalibration(NOT_ENOUGH_POSES, "%d poses, at least %d needed"
                              % (len(arm), cfg.min_poses))
    spread = _rotation_spread(arm)
    if spread < cfg.min_rotation_spread:
        return ArmCalibration(DEGENERATE, "the wrist's rotations between poses reach %.2f rad "
                              "about a second axis (< %.2f): the camera-to-arm transform is not "
                              "observable; turn the wrist about more axes"
                              % (spread, cfg.min_rotation_spread))
    used = list(range(len(arm)))
    rejected = []
    while True:
        a, o = arm[used], observed[used]
        x_t, y_t = _initial(a, o)
        x_t, y_t = _refine(x_t, y_t, a, o, cfg.rotation_weight)
        dp, dr = _residuals(x_t, y_t, a, o)
        limit = max(cfg.outlier_factor * float(np.median(dp)), cfg.outlier_floor)
        worst = int(np.argmax(dp))
        if dp[worst] <= limit:
            break
        if len(used) - 1 < cfg.min_poses:
            return ArmCalibration(NOT_ENOUGH_POSES, "%d poses left after rejecting %d outliers "
                                  "(residual > %.1f mm), at least %d needed"
                                  % (len(used) - 1, len(rejected) + 1, 1000 * limit,
                                     cfg.min_poses), rejected=rejected + [used[worst]])
        rejected.append(used.pop(worst))
    msg = "%d poses (%d rejected), residual median %.2f mm / %.3f deg, max %.2f mm" % (
        len(used), len(rejected), 1000 * np.median(dp), np.degrees(np.median(dr)),
        1000 * np.max(dp))
    return ArmCalibration(SUCCESS, msg, x_t, y_t, list(1000 * dp), list(np.degrees(dr)),
                          used, rejected)


def model_correction(urdf_xml) -> np.ndarray:
    """[x, y, z, roll, pitch, yaw]: the arm_mount_correction a model was loaded with (its
    arm_mount_correction link, urdf/mbot_kinova.urdf.xacro), zeros without one."""
    import xml.etree.ElementTree as ElementTree

    from vs_grasping.robot.chain import fixed_transform       # deferred: KDL
    from vs_grasping.robot.names import ARM_CORRECTION_FRAME, BASE_FRAME
    links = {link.get("name") for link in ElementTree.fromstring(urdf_xml).findall("link")}
    if ARM_CORRECTION_FRAME not in links:
        return np.zeros(6)
    return pose6_from_matrix(fixed_transform(urdf_xml, BASE_FRAME, ARM_CORRECTION_FRAME))


def online_correction(observed_base_T_hand, model_base_T_hand) -> np.ndarray:
    """4x4 C in base_link with real = C x model for the whole arm: the hand the wrist tags show
    (through the believed camera) against the arm model's at the same joints. A mount error
    moves the arm's root, so one C holds at every joint configuration; a camera mount error
    folds in too, which is what planning against that camera's map needs."""
    return np.asarray(observed_base_T_hand, float) @ _inverse(np.asarray(model_base_T_hand,
                                                                          float))


def correction_size(correction):
    """(m, rad): how far a correction C moves the hand's reference point (its translation) and
    by what angle it turns."""
    c = np.asarray(correction, float)
    return (float(np.linalg.norm(c[:3, 3])),
            float(np.linalg.norm(Rotation.from_matrix(c[:3, :3]).as_rotvec())))


def urdf_with_arm_correction(urdf_xml, correction) -> str:
    """The URDF with the arm moved by C (4x4, base_link axes; real = C x model): the first joint
    of the fixed chain base_link -> ... -> arm root gets C in front of its origin (the chain
    must hang from base_link through fixed joints). Raises ValueError when it does not."""
    import xml.etree.ElementTree as ElementTree

    from vs_grasping.robot.names import ARM_ROOT_FRAME, BASE_FRAME
    root = ElementTree.fromstring(urdf_xml.encode() if isinstance(urdf_xml, str) else urdf_xml)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    link, joint = ARM_ROOT_FRAME, None
    while link != BASE_FRAME:
        joint = by_child.get(link)
        if joint is None:
            raise ValueError("the arm root %s does not hang from %s" % (ARM_ROOT_FRAME,
                                                                       BASE_FRAME))
        if joint.get("type") != "fixed":
            raise ValueError("joint %s between %s and the arm root is not fixed: the arm "
                             "cannot be corrected in front of it" % (joint.get("name"),
                                                                     BASE_FRAME))
        link = joint.find("parent").get("link")
    origin = joint.find("origin")
    if origin is None:
        origin = ElementTree.SubElement(joint, "origin")
    current = [float(v) for v in (origin.get("xyz", "0 0 0").split() +
                                  origin.get("rpy", "0 0 0").split())]
    pose = pose6_from_matrix(np.asarray(correction, float) @ matrix_from_pose6(current))
    origin.set("xyz", " ".join(repr(float(v)) for v in pose[:3]))
    origin.set("rpy", " ".join(repr(float(v)) for v in pose[3:]))
    return ElementTree.tostring(root, encoding="unicode")


def mount_correction(error, current=(0.0,) * 6):
    """[x, y, z, roll, pitch, yaw]: the arm_mount_correction (urdf/mbot_kinova.urdf.xacro: in
    base_link axes in front of the arm mount) that puts the believed arm root on the measured
    one, for a model that already carries the correction `current` when `mount_error` found
    `error` (the inverse of `error` for a model without one)."""
    return pose6_from_matrix(_inverse(matrix_from_pose6(error)) @ matrix_from_pose6(current))


def mount_error(believed_base_T_arm_root, believed_base_T_camera, camera_T_arm_root):
    """[x, y, z, roll, pitch, yaw] (m, rad): the arm_mount_error (urdf/mbot_kinova.urdf.xacro's
    convention: the believed arm root is the true one moved by it, in base_link axes) that the
    calibration finds, with the camera where the model believes it (camera errors fold in)."""
    measured = np.asarray(believed_base_T_camera, float) @ np.asarray(camera_T_arm_root, float)
    return pose6_from_matrix(np.asarray(believed_base_T_arm_root, float) @ _inverse(measured))
