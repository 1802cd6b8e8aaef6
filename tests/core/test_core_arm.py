"""Arm models: forward kinematics against a plain DH product, Jacobians against finite
differences, offsets, limits, URDF loading and its errors."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from core_helpers import planar_config

from smartdevice.arm import UR_ALPHA, UR_DH, UR_QD_MAX, ArmModel, dh_transform, pose_to_se3
from smartdevice.config import config_from_dict
from smartdevice.core import AvoidanceCore
from smartdevice.errors import ArmModelError, ConfigError

MODELS = sorted(UR_DH)


def _dh_product(model: str, q: np.ndarray) -> np.ndarray:
    dh = UR_DH[model]
    transform = np.eye(4)
    for k in range(6):
        transform = transform @ dh_transform(dh["d"][k], dh["a"][k], UR_ALPHA[k], q[k])
    return transform


@pytest.mark.parametrize("model", MODELS)
def test_forward_kinematics_matches_the_dh_product(model):
    arm = ArmModel.from_config(config_from_dict({"arm": {"model": model}}).arm)
    rng = np.random.default_rng(len(model))
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        kin = arm.kinematics(q)
        expected = _dh_product(model, q)
        np.testing.assert_allclose(kin.tcp_position, expected[0:3, 3], atol=1e-12)
        np.testing.assert_allclose(kin.tcp_rotation, expected[0:3, 0:3], atol=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_point_and_tcp_jacobians_match_finite_differences(model):
    config = config_from_dict({"arm": {"model": model, "tcp": [0.01, -0.02, 0.15, 0.1, 0, 0]}})
    arm = ArmModel.from_config(config.arm)
    rng = np.random.default_rng(1 + len(model))
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, 6)
        kin = arm.kinematics(q)
        for j in range(6):
            step = np.zeros(6)
            step[j] = h
            plus, minus = arm.kinematics(q + step), arm.kinematics(q - step)
            np.testing.assert_allclose(
                (plus.points - minus.points) / (2 * h), kin.jacobians[:, :, j], atol=1e-8
            )
            np.testing.assert_allclose(
                (plus.tcp_position - minus.tcp_position) / (2 * h),
                kin.tcp_jacobian[0:3, j],
                atol=1e-8,
            )
            # Angular part: R(q + h) R(q - h)^T = exp(2 h w_j).
            omega = pin.log3(plus.tcp_rotation @ minus.tcp_rotation.T) / (2 * h)
            np.testing.assert_allclose(omega, kin.tcp_jacobian[3:6, j], atol=1e-7)


def test_tcp_and_base_offsets_compose_like_ur_poses():
    tcp = [0.0, 0.0, 0.2, 0.0, 0.0, 0.3]
    base = [0.5, -0.2, 0.8, 0.0, 0.0, math.pi / 2]
    arm = ArmModel.from_config(config_from_dict({"arm": {"tcp": tcp, "base": base}}).arm)
    q = np.array([0.2, -1.0, 1.3, -0.5, 0.4, 0.1])
    expected = pose_to_se3(base).homogeneous @ _dh_product("ur5", q) @ pose_to_se3(tcp).homogeneous
    kin = arm.kinematics(q)
    np.testing.assert_allclose(kin.tcp_position, expected[0:3, 3], atol=1e-12)
    np.testing.assert_allclose(kin.tcp_rotation, expected[0:3, 0:3], atol=1e-12)
    # The tool gets its own capsule from the flange to the TCP.
    assert arm.capsules[-1].name == "tool"
    np.testing.assert_allclose(kin.points[-1], expected[0:3, 3], atol=1e-12)
    flange = pose_to_se3(base).homogeneous @ _dh_product("ur5", q)
    np.testing.assert_allclose(kin.points[-2], flange[0:3, 3], atol=1e-12)


def test_joint_limits_and_overrides():
    arm = ArmModel.from_config(config_from_dict({"arm": {"model": "ur10e"}}).arm)
    np.testing.assert_allclose(arm.qd_max, UR_QD_MAX["ur10e"])
    np.testing.assert_allclose(arm.q_max, [2 * math.pi] * 6)
    limited = config_from_dict({"arm": {"q_min": [-1] * 6, "q_max": [1] * 6, "qd_max": [0.5] * 6}})
    arm = ArmModel.from_config(limited.arm)
    np.testing.assert_allclose([arm.q_min, arm.q_max, arm.qd_max], [[-1] * 6, [1] * 6, [0.5] * 6])


def test_capsules_follow_the_tubes_and_base_axis_points_are_static():
    arm = ArmModel.from_config(config_from_dict({}).arm)
    names = [c.name for c in arm.capsules]
    assert names[0] == "shoulder column" and names[-1] == "wrist 3"
    # The shoulder column and the shoulder housing's inner end lie on joint 1's axis.
    assert arm.static_points.tolist()[:3] == [True, True, True]
    assert not arm.static_points[3:].any()
    custom = ArmModel.from_config(config_from_dict({"arm": {"link_radii": [0.1] * 8}}).arm)
    np.testing.assert_allclose(custom.radii, [0.1] * 8)


def test_wrong_radius_count_names_the_capsules():
    with pytest.raises(ArmModelError, match="has 8 capsules"):
        ArmModel.from_config(config_from_dict({"arm": {"link_radii": [0.1] * 3}}).arm)


def test_urdf_arm_with_missing_frame_or_file_is_a_config_error(tmp_path):
    config = planar_config(tmp_path)
    core = AvoidanceCore(config)
    assert core.nq == 2
    bad_frame = planar_config(
        tmp_path,
        arm={**_arm_dict(config), "flange_frame": "no_such_frame"},
    )
    # Each names the key at fault once: "FILE: arm.flange_frame: no frame ...".
    with pytest.raises(ConfigError, match="no frame 'no_such_frame'") as info:
        AvoidanceCore(bad_frame)
    assert (info.value.key, str(info.value).count("arm")) == ("arm.flange_frame", 1)
    missing = planar_config(tmp_path, arm={**_arm_dict(config), "urdf": str(tmp_path / "x.urdf")})
    with pytest.raises(ConfigError, match=r": arm\.urdf: no such file") as info:
        AvoidanceCore(missing)
    assert info.value.key == "arm.urdf"
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link", encoding="utf-8")
    broken = planar_config(
        tmp_path, arm={**_arm_dict(config), "urdf": str(tmp_path / "broken.urdf")}
    )
    with pytest.raises(ConfigError, match=r": arm\.urdf: pinocchio cannot parse"):
        AvoidanceCore(broken)


def _arm_dict(config):
    arm = config.arm
    return {
        "model": "urdf",
        "urdf": arm.urdf,
        "flange_frame": arm.flange_frame,
        "capsules": [
            {"frame": c.frame, "a": list(c.a), "b": list(c.b), "radius": c.radius}
            for c in arm.capsules
        ],
    }


@pytest.mark.parametrize("model", ["ur5", "ur10e"])
def test_point_jacobian_blocks_match_pinocchio_frame_jacobians(model):
    # The blocks are built from the WORLD joint Jacobian by our own algebra; pinocchio's
    # frame Jacobians at frames placed on the capsule end points are the reference.
    config = config_from_dict(
        {
            "arm": {
                "model": model,
                "base": [0.3, -0.2, 0.1, 0.2, -0.4, 1.0],
                "tcp": [0, 0, 0.1, 0, 0, 0],
            }
        }
    )
    arm = ArmModel.from_config(config.arm)
    reference = arm.model.copy()
    frames = []
    for i, capsule in enumerate(arm.capsules):
        for end, local in (("a", capsule.a), ("b", capsule.b)):
            placement = pin.SE3(np.eye(3), np.array(local, dtype=float))
            frame = pin.Frame(f"point{i}{end}", capsule.joint, 0, placement, pin.OP_FRAME)
            frames.append(reference.addFrame(frame))
    data = reference.createData()
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = rng.uniform(-math.pi, math.pi, arm.nq)
        kin = arm.kinematics(q)
        pin.computeJointJacobians(reference, data, q)
        pin.updateFramePlacements(reference, data)
        for e, frame in enumerate(frames):
            jacobian = pin.getFrameJacobian(reference, data, frame, pin.LOCAL_WORLD_ALIGNED)[0:3]
            position = data.oMf[frame].translation
            np.testing.assert_allclose(kin.points[e], position, atol=1e-12)
            np.testing.assert_allclose(kin.blocks[0:3, e], jacobian, atol=1e-12)
            np.testing.assert_allclose(kin.jacobians[e], jacobian, atol=1e-12)
            np.testing.assert_allclose(kin.blocks[3, e], -(position @ jacobian), atol=1e-12)
