"""Body dimensions and the rigid skeleton: Winter's height fractions, overrides, validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imumocap import config
from imumocap.bones import BONE_INDEX, JOINT_INDEX
from imumocap.errors import ConfigError, ImuMocapError
from imumocap.skeleton.model import HEIGHT_FRACTIONS, BodyParams, BodyParamsError, Skeleton


def test_default_lengths_are_winter_fractions_of_height():
    n = BodyParams(height_m=2.0).lengths()
    # Drillis & Contini via Winter, fig. 4.1 (the brief's table).
    assert n["thigh_length_m"] == pytest.approx(0.245 * 2.0, abs=1e-12)
    assert n["shin_length_m"] == pytest.approx(0.246 * 2.0, abs=1e-12)
    assert n["ankle_height_m"] == pytest.approx(0.039 * 2.0, abs=1e-12)
    assert n["upper_arm_length_m"] == pytest.approx(0.186 * 2.0, abs=1e-12)
    assert n["forearm_length_m"] == pytest.approx(0.146 * 2.0, abs=1e-12)
    assert n["hand_length_m"] == pytest.approx(0.108 * 2.0, abs=1e-12)
    assert n["shoulder_half_width_m"] == pytest.approx(0.259, abs=1e-12)
    assert n["hip_half_width_m"] == pytest.approx(0.191, abs=1e-12)
    assert n["foot_length_m"] == pytest.approx(0.152 * 2.0, abs=1e-12)


def test_every_length_is_overridable():
    assert set(HEIGHT_FRACTIONS) == {
        f.name for f in dataclasses.fields(BodyParams) if f.name != "height_m"
    }
    body = BodyParams(height_m=1.6, thigh_length_m=0.5, foot_length_m=0.3)
    n = body.lengths()
    assert n["thigh_length_m"] == 0.5
    assert n["foot_length_m"] == 0.3
    assert n["shin_length_m"] == pytest.approx(0.246 * 1.6, abs=1e-12)
    sk = Skeleton.from_body(body)
    assert sk.length_m[BONE_INDEX["thigh_r"]] == pytest.approx([0.0, 0.0, -0.5])
    assert sk.foot_length_m == 0.3


@pytest.mark.parametrize(
    "kwargs",
    [
        {"thigh_length_m": 0.05},
        {"shin_length_m": 3.0},
        {"ankle_height_m": -0.01},
        {"ankle_height_m": float("nan")},
        {"hand_length_m": "long"},
        {"shoulder_drop_m": 0.29, "torso_length_m": 0.2},
    ],
)
def test_implausible_bodies_are_rejected(kwargs):
    with pytest.raises(BodyParamsError) as info:
        BodyParams(**kwargs)
    assert isinstance(info.value, ConfigError)
    assert isinstance(info.value, ValueError)
    assert "body." in str(info.value)


def test_config_names_the_bad_body_key():
    with pytest.raises(ConfigError, match=r"body\.thigh_length_m: expected a value in \[0.15"):
        config.from_mapping(config.Config, {"schema_version": 1, "body": {"thigh_length_m": 9}})
    cfg = config.from_mapping(config.Config, {"schema_version": 1, "body": {"shin_length_m": 0.4}})
    assert cfg.body.shin_length_m == 0.4


def test_rest_pose_stands_on_the_floor_at_winter_heights():
    h = 1.80
    sk = Skeleton.from_body(BodyParams(height_m=h))
    pose = sk.rest_pose()
    z = {name: pose.joint(name)[2] for name in JOINT_INDEX}
    for side in ("l", "r"):
        assert z[f"ankle_{side}"] == pytest.approx(0.039 * h, abs=1e-12)
        assert z[f"knee_{side}"] == pytest.approx(0.285 * h, abs=1e-12)
        assert z[f"hip_{side}"] == pytest.approx(0.530 * h, abs=1e-12)
        assert z[f"shoulder_{side}"] == pytest.approx(0.818 * h, abs=1e-12)
        assert z[f"elbow_{side}"] == pytest.approx((0.818 - 0.186) * h, abs=1e-12)
        assert z[f"wrist_{side}"] == pytest.approx((0.818 - 0.186 - 0.146) * h, abs=1e-12)
    assert z["pelvis"] == pytest.approx(0.530 * h, abs=1e-12)
    assert z["spine"] == pytest.approx(0.630 * h, abs=1e-12)
    assert z["neck"] == pytest.approx(0.844 * h, abs=1e-12)
    # Left is -X, right +X, mirror images; everyone in the plane y = 0, facing +Y.
    p = pose.p_world_joint
    assert pose.joint("shoulder_l")[0] == pytest.approx(-0.259 * h / 2, abs=1e-12)
    assert pose.joint("hip_r")[0] == pytest.approx(0.191 * h / 2, abs=1e-12)
    assert np.all(p[:, 1] == 0.0)
    for a, b in (("ankle_l", "ankle_r"), ("wrist_l", "wrist_r"), ("knee_l", "knee_r")):
        assert pose.joint(a) == pytest.approx(pose.joint(b) * [-1, 1, 1], abs=1e-12)
    assert pose.planted == 0
    assert np.array_equal(pose.q_world_bone, np.tile([1.0, 0, 0, 0], (10, 1)))


def test_skeleton_is_frozen_and_validated():
    sk = Skeleton.from_body()
    with pytest.raises(ValueError):
        sk.length_m[0, 2] = 1.0  # read-only array
    with pytest.raises(dataclasses.FrozenInstanceError):
        sk.height_m = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="shape"):
        Skeleton(sk.base_offset_m[:9], sk.length_m, 1.7, 0.07, 0.26, 0.19)
    bad = sk.base_offset_m.copy()
    bad[BONE_INDEX["shin_l"]] += [0.0, 0.0, 0.01]  # shin no longer starts at the knee
    with pytest.raises(ValueError, match="shin_l starts at the tip of thigh_l"):
        Skeleton(bad, sk.length_m, 1.7, 0.07, 0.26, 0.19)
    with pytest.raises(ValueError, match="ankle_height_m"):
        Skeleton(sk.base_offset_m, sk.length_m, 1.7, 0.0, 0.26, 0.19)


def test_body_errors_are_imumocap_errors():
    assert issubclass(BodyParamsError, ImuMocapError)
