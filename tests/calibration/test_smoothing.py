"""Smoothing: off by default, the paper's blend, and the One Euro filter on rotations."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap import config
from imumocap.bones import BONE_INDEX, N_BONES
from imumocap.calibration.params import SmoothingParams
from imumocap.calibration.smoothing import OneEuroRotationFilter, RotationSmoother
from imumocap.errors import ConfigError
from imumocap.geometry import quat

SEED = 99
DT = 0.01


def about_x(angle_rad):
    return np.tile(quat.from_rotvec([angle_rad, 0.0, 0.0]), (N_BONES, 1))


def ramp_lag_s(params: SmoothingParams, omega: float) -> float:
    sm = RotationSmoother(params)
    for k in range(400):
        t = k * DT
        q = about_x(omega * max(0.0, t - 1.0))
        out = sm.update(t, q)
    return float(quat.angle_between(out[0], q[0]) / omega)


def test_off_by_default_passes_input_through():
    sm = RotationSmoother(SmoothingParams())
    q = quat.random(np.random.default_rng(SEED), (N_BONES,))
    assert not sm.enabled
    assert sm.update(0.0, q) is q
    assert sm.update(0.01, q) is q


def test_blend_is_slerp_toward_the_new_rotation():
    rng = np.random.default_rng(SEED)
    sm = RotationSmoother(SmoothingParams(method="blend", blend_alpha=0.3))
    qs = quat.random(rng, (5, N_BONES))
    prev = sm.update(0.0, qs[0])
    np.testing.assert_allclose(prev, qs[0])  # the first frame passes through
    for k in range(1, 5):
        out = sm.update(k * DT, qs[k])
        quat.assert_quat_close(out, quat.slerp(prev, qs[k], 0.3), atol_rad=1e-9)
        prev = out


def test_blend_lags_one_frame_at_alpha_half():
    lag = ramp_lag_s(SmoothingParams(method="blend", blend_alpha=0.5), 2.0)
    assert lag == pytest.approx(DT, rel=1e-6)  # (1 - alpha) / alpha frames


def test_one_euro_lag_follows_the_adaptive_cutoff():
    params = SmoothingParams(method="one_euro")
    lags = {w: ramp_lag_s(params, w) for w in (1.0, 3.0, 10.0)}
    for w, lag in lags.items():
        expected = 1.0 / (2 * np.pi * (params.min_cutoff_hz + params.beta * w))
        assert lag == pytest.approx(expected, rel=0.1), (w, lag, expected)
    assert lags[10.0] < lags[3.0] < lags[1.0]  # faster motion, less lag


def test_one_euro_step_converges_monotonically():
    sm = RotationSmoother(SmoothingParams(method="one_euro"))
    sm.update(0.0, about_x(0.0))
    target = np.radians(30.0)
    angles = []
    for k in range(1, 300):
        out = sm.update(k * DT, about_x(target))
        angles.append(quat.angle_between(out[0], quat.IDENTITY))
    a = np.array(angles)
    assert np.all(np.diff(a) >= -1e-12)
    assert a[-1] == pytest.approx(target, abs=np.radians(0.05))
    assert a[0] < 0.5 * target  # it does smooth


def test_one_euro_reduces_jitter_at_rest():
    rng = np.random.default_rng(SEED)
    sm = RotationSmoother(SmoothingParams(method="one_euro"))
    base = quat.random(rng, (N_BONES,))
    raw_err, out_err = [], []
    for k in range(500):
        noise = quat.from_rotvec(rng.normal(scale=np.radians(0.5), size=(N_BONES, 3)))
        q = quat.multiply(noise, base)
        out = sm.update(k * DT, q)
        if k > 100:
            raw_err.append(quat.angle_between(q, base))
            out_err.append(quat.angle_between(out, base))
    assert np.sqrt(np.mean(np.square(out_err))) < 0.35 * np.sqrt(np.mean(np.square(raw_err)))


def test_per_bone_override_smooths_only_that_bone():
    rng = np.random.default_rng(SEED)
    sm = RotationSmoother(SmoothingParams(per_bone={"forearm_r": "one_euro"}))
    i = BONE_INDEX["forearm_r"]
    qs = quat.random(rng, (3, N_BONES))
    for k in range(3):
        out = sm.update(k * DT, qs[k])
    others = [j for j in range(N_BONES) if j != i]
    np.testing.assert_array_equal(out[others], qs[2][others])
    assert quat.angle_between(out[i], qs[2][i]) > np.radians(1.0)


def test_mixed_methods():
    rng = np.random.default_rng(SEED)
    params = SmoothingParams(method="blend", per_bone={"pelvis": "one_euro", "torso": "none"})
    sm = RotationSmoother(params)
    qs = quat.random(rng, (2, N_BONES))
    sm.update(0.0, qs[0])
    out = sm.update(DT, qs[1])
    np.testing.assert_array_equal(out[1], qs[1][1])  # torso: none
    quat.assert_quat_close(out[2:], quat.slerp(qs[0][2:], qs[1][2:], params.blend_alpha))


def test_repeated_timestamp_and_sign_flip_are_harmless():
    f = OneEuroRotationFilter(1.0, 0.3, 1.0)
    q = quat.random(np.random.default_rng(SEED), (4,))
    a = f(0.0, q)
    b = f(0.0, quat.random(np.random.default_rng(1), (4,)))  # no time passed: unchanged
    np.testing.assert_array_equal(a, b)
    for k in range(1, 50):
        out = f(k * DT, q if k % 2 else -q)  # the same rotations, sign flipping
    quat.assert_quat_close(out, q, atol_rad=1e-9)
    np.testing.assert_allclose(f.speed_rad_s, 0.0, atol=1e-4)  # arccos resolution / dt
    f.reset()
    assert f.speed_rad_s is None


def test_unknown_bone_in_per_bone_is_a_config_error():
    with pytest.raises(ConfigError, match=r"per_bone: unknown bone"):
        config.from_mapping(SmoothingParams, {"per_bone": {"hand_r": "blend"}})
