"""Rotation averages: mean_rotation (eigenvector method) and window_mean (a pose from a stream)."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap.calibration.averaging import mean_rotation, window_mean
from imumocap.errors import CalibrationError, QuaternionError
from imumocap.geometry import quat

SEED = 4242


def noisy(rng, q_center, shape, rms_deg):
    """Readings (*shape, 4) of ``q_center`` with white noise of ``rms_deg`` RMS, each its own."""
    sigma = np.radians(rms_deg) / np.sqrt(3.0)
    shape = (shape,) if isinstance(shape, int) else shape
    return quat.multiply(q_center, quat.from_rotvec(rng.normal(0.0, sigma, (*shape, 3))))


def test_mean_of_two_is_slerp_halfway_whatever_the_signs():
    rng = np.random.default_rng(SEED)
    q1 = quat.random(rng, (50,))
    q2 = quat.multiply(q1, quat.from_rotvec(rng.normal(0.0, 0.5, (50, 3))))  # up to ~90 deg apart
    halfway = quat.slerp(q1, q2, 0.5)
    flips = rng.choice([-1.0, 1.0], size=(50, 2, 1))
    pair = np.stack((q1, q2), axis=-2) * flips
    mean = mean_rotation(pair)
    quat.assert_quat_close(mean, halfway, atol_rad=1e-9)
    # the result stays in the first input's hemisphere
    assert np.all(np.einsum("ni,ni->n", mean, pair[:, 0]) > 0.0)


def test_mean_of_a_symmetric_spread_is_its_centre():
    rng = np.random.default_rng(SEED)
    center = quat.random(rng)
    rv = rng.normal(0.0, 0.1, (6, 3))
    q = quat.multiply(center, quat.from_rotvec(np.concatenate((rv, -rv))))
    quat.assert_quat_close(mean_rotation(q), center, atol_rad=1e-12)


def test_mean_of_noisy_readings_shrinks_the_noise_by_sqrt_n():
    rng = np.random.default_rng(SEED)
    center = quat.random(rng, (200,))
    q = noisy(rng, center[:, None], (200, 50), 0.5)  # (200, 50, 4): 50 readings at 0.5 deg RMS
    err_deg = np.degrees(quat.angle_between(mean_rotation(q), center))
    rms = float(np.sqrt(np.mean(err_deg**2)))
    assert rms == pytest.approx(0.5 / np.sqrt(50.0), rel=0.15), rms  # 0.071 deg


def test_mean_agrees_with_the_sign_aligned_normalised_mean_for_close_readings():
    rng = np.random.default_rng(SEED)
    center = quat.random(rng, (20,))
    q = noisy(rng, center[:, None], (20, 10), 3.0) * rng.choice([-1.0, 1.0], (20, 10, 1))
    aligned = q * np.sign(np.einsum("mni,mi->mn", q, q[:, 0]))[..., None]
    simple = quat.normalize(aligned.sum(axis=-2))
    assert np.degrees(quat.angle_between(mean_rotation(q), simple)).max() < 1e-3


def test_weights_zero_ignores_a_reading_and_one_reading_is_itself():
    rng = np.random.default_rng(SEED)
    q = quat.random(rng, (3,))
    quat.assert_quat_close(mean_rotation(q, [1.0, 1.0, 0.0]), mean_rotation(q[:2]), 1e-9)
    quat.assert_quat_close(mean_rotation(q[:1]), q[0], 1e-12)


@pytest.mark.parametrize(
    "q, w",
    [
        (np.zeros((0, 4)), None),
        (np.ones((3, 3)), None),
        (np.array([[1.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]]), None),
        (np.array([[1.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0]]), None),
        (np.tile(quat.IDENTITY, (2, 1)), [1.0, -1.0]),
        (np.tile(quat.IDENTITY, (2, 1)), [0.0, 0.0]),
    ],
)
def test_mean_rejects_bad_input(q, w):
    with pytest.raises(QuaternionError):
        mean_rotation(q, w)


def test_window_mean_takes_the_samples_of_the_last_window_only():
    rng = np.random.default_rng(SEED)
    held = quat.random(rng)
    t = np.arange(0.0, 4.0001, 0.01)  # 100 Hz up to the pose instant at 4 s
    q = noisy(rng, held, t.shape[0], 0.5)
    q[t <= 3.5] = quat.random(rng, (int(np.sum(t <= 3.5)),))  # the player still moving before
    perm = rng.permutation(t.shape[0])  # any sample order
    got = window_mean(t[perm], q[perm], 4.0, 0.5)
    quat.assert_quat_close(got, mean_rotation(q[t > 3.5]), atol_rad=1e-12)
    assert np.degrees(quat.angle_between(got, held)) < 0.25


def test_window_mean_falls_back_to_the_latest_sample_and_names_a_missing_one():
    t = np.array([0.0, 1.0, 2.0])
    q = quat.about_z(np.radians([0.0, 10.0, 20.0]))
    quat.assert_quat_close(window_mean(t, q, 1.5, 0.2), q[1], atol_rad=1e-12)
    with pytest.raises(CalibrationError, match="no sample at or before"):
        window_mean(t, q, -1.0, 0.5)
    with pytest.raises(CalibrationError, match="window_s"):
        window_mean(t, q, 1.5, 0.0)
    with pytest.raises(QuaternionError):
        window_mean(t, q[:2], 1.5, 0.5)
