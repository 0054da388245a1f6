"""The calibration's correction in the believed model: urdf/mbot_kinova.urdf.xacro's
arm_mount_correction, robot.model's YAML reader and `robot_description` command, and
arm_calibration.mount_correction composing with a correction the model already has."""
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from vs_grasping.robot import arm_calibration as cal
from vs_grasping.robot.chain import fixed_transform
from vs_grasping.robot.model import load_robot_urdf, main, read_arm_mount_correction
from vs_grasping.robot.names import ARM_CORRECTION_FRAME, ARM_ROOT_FRAME, BASE_FRAME

TRUE_URDF = load_robot_urdf()
TRUE_ROOT = fixed_transform(TRUE_URDF, BASE_FRAME, ARM_ROOT_FRAME)


def believed_root(error, correction=""):
    return fixed_transform(load_robot_urdf(arm_mount_error=error,
                                           arm_mount_correction=correction),
                           BASE_FRAME, ARM_ROOT_FRAME)


def found_error(error, correction=""):
    """What calibrate_arm_mount finds for that model with a perfect measurement (the camera is
    where the model believes it: no camera error here)."""
    measured_in_camera = TRUE_ROOT          # camera frame = base_link here
    return cal.mount_error(believed_root(error, correction), np.eye(4), measured_in_camera)


@pytest.mark.parametrize("error", [[0.0, -0.08, 0.0, 0.0, 0.0, 0.0],
                                   [0.10, 0.0, 0.05, 0.05, -0.03, 0.17]])
def test_the_correction_puts_the_believed_arm_on_the_true_one(error):
    assert np.abs(believed_root(error)[:3, 3] - TRUE_ROOT[:3, 3]).max() > 0.05
    first = found_error(error)
    np.testing.assert_allclose(first, error, atol=1e-9)
    fixed = cal.mount_correction(first)
    np.testing.assert_allclose(believed_root(error, fixed), TRUE_ROOT, atol=1e-9)
    # a second calibration of the corrected model finds nothing left to correct
    np.testing.assert_allclose(found_error(error, fixed), np.zeros(6), atol=1e-9)


def test_a_recalibration_composes_with_the_correction_the_model_has():
    error = [0.02, 0.06, -0.03, 0.0, 0.04, -0.1]
    partial = [0.01, 0.0, 0.0, 0.0, 0.0, 0.05]          # an old, wrong correction
    left = found_error(error, partial)
    assert np.abs(left).max() > 0.01
    new = cal.mount_correction(left, partial)
    np.testing.assert_allclose(believed_root(error, new), TRUE_ROOT, atol=1e-9)
    # taking the inverse of what was left alone (ignoring the model's correction) is wrong
    wrong = believed_root(error, cal.mount_correction(left))
    assert np.abs(wrong[:3, 3] - TRUE_ROOT[:3, 3]).max() > 0.005


def links(urdf):
    return {link.get("name") for link in ElementTree.fromstring(urdf).findall("link")}


def test_no_correction_keeps_the_true_robots_tree():
    assert ARM_CORRECTION_FRAME not in links(TRUE_URDF)
    assert ARM_CORRECTION_FRAME in links(load_robot_urdf(arm_mount_correction="0 0 0 0 0 0"))
    np.testing.assert_allclose(cal.model_correction(TRUE_URDF), np.zeros(6))
    c = [0.01, -0.02, 0.03, 0.01, 0.02, -0.05]
    np.testing.assert_allclose(cal.model_correction(load_robot_urdf(arm_mount_correction=c)), c,
                               atol=1e-9)


def test_yaml_reader_and_command(tmp_path, capsys):
    good = tmp_path / "cal.yaml"
    good.write_text('arm_mount_error: "0 0.08 0 0 0 0"\n'
                    'arm_mount_correction: "0.0 -0.08 0.0 0.0 0.0 0.0"\n')
    assert [float(v) for v in read_arm_mount_correction(str(good)).split()] == \
        [0.0, -0.08, 0.0, 0.0, 0.0, 0.0]
    assert main(["arm_mount_error:=0 0.08 0 0 0 0", "arm_mount_correction:=%s" % good]) == 0
    urdf = capsys.readouterr().out
    np.testing.assert_allclose(fixed_transform(urdf, BASE_FRAME, ARM_ROOT_FRAME), TRUE_ROOT,
                               atol=1e-9)
    assert main(["arm_mount_correction:="]) == 0
    assert ARM_CORRECTION_FRAME not in links(capsys.readouterr().out)
    for text, reason in (("arm_mount_error: '1 2 3 4 5 6'\n", "no key arm_mount_correction"),
                         ("arm_mount_correction: '1 2 3'\n", "6 finite numbers"),
                         ("arm_mount_correction: [1, 2\n", "cal.yaml")):
        good.write_text(text)
        with pytest.raises(ValueError, match=reason):
            read_arm_mount_correction(str(good))
        assert main(["arm_mount_correction:=%s" % good]) == 2
        assert reason in capsys.readouterr().err or reason == "cal.yaml"
    assert main(["arm_mount_correction:=%s" % (tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    assert main(["no_separator"]) == 2


# ---------------------------------------------------------------- the online correction
@pytest.mark.parametrize("error,correction", [
    ([0.10, 0.0, 0.0, 0.0, 0.0, 0.0], ""),
    ([0.0, 0.05, 0.05, 0.08, 0.0, -0.17], ""),
    ([0.02, -0.03, 0.01, 0.0, 0.03, 0.05], "0.01 0 0 0 0 0.02")])
def test_one_seen_hand_pose_corrects_the_whole_arm(error, correction):
    """The tags' hand against the model's at one configuration gives C; the model rebuilt with
    C puts the hand where the true arm has it at every other configuration too."""
    from vs_grasping.planning.kinematics import ArmKinematics
    from vs_grasping.robot.names import HAND_FRAME
    believed = load_robot_urdf(arm_mount_error=error, arm_mount_correction=correction)
    true_arm = ArmKinematics(TRUE_URDF, root=BASE_FRAME, tip=HAND_FRAME)
    model = ArmKinematics(believed, root=BASE_FRAME, tip=HAND_FRAME)
    seen_at = np.array([-1.0, 3.6, 1.2, -2.0, 1.4, 0.5])
    c = cal.online_correction(true_arm.fk(seen_at), model.fk(seen_at))
    shift, angle = cal.correction_size(c)
    assert shift > 0.01 or angle > 0.01
    corrected = ArmKinematics(cal.urdf_with_arm_correction(believed, c), root=BASE_FRAME,
                              tip=HAND_FRAME)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = true_arm.random_q(rng)
        np.testing.assert_allclose(corrected.fk(q), true_arm.fk(q), atol=1e-9)
        assert np.abs(model.fk(q)[:3, 3] - true_arm.fk(q)[:3, 3]).max() > 0.005
    # the calibration file's link is kept: the correction goes in front of it
    assert (ARM_CORRECTION_FRAME in links(cal.urdf_with_arm_correction(believed, c))) == \
        bool(correction)


def test_a_correction_needs_a_fixed_chain_from_base_link():
    c = cal.matrix_from_pose6([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])
    moving = TRUE_URDF.replace('name="arm_mount_error_joint" type="fixed"',
                               'name="arm_mount_error_joint" type="prismatic"')
    assert moving != TRUE_URDF
    with pytest.raises(ValueError, match="not fixed"):
        cal.urdf_with_arm_correction(moving, c)
    orphan = TRUE_URDF.replace('<parent link="base_link"/>\n    <child link="arm_mount"/>',
                               '<parent link="nowhere"/>\n    <child link="arm_mount"/>')
    assert orphan != TRUE_URDF
    with pytest.raises(ValueError, match="does not hang from"):
        cal.urdf_with_arm_correction(orphan, c)
    assert cal.correction_size(np.eye(4)) == (0.0, 0.0)
