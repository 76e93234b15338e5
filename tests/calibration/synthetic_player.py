"""A synthetic player wearing ten sensors, for the calibration tests.

Each sensor reports ``q_ref_sensor = q_ref_world * about_z(phi) * q_true * q_bone_sensor``:
``q_ref_world`` its reference heading (any angle), ``phi`` how far the player stands off square to
the screen, ``q_true`` the bone's rotation in the player's own facing frame, ``q_bone_sensor`` the
strap's mounting rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imumocap.bones import BONE_INDEX, N_BONES
from imumocap.calibration.calibrate import ideal_rotations
from imumocap.calibration.params import CalibrationParams
from imumocap.geometry import quat

IDENT = np.tile(quat.IDENTITY, (N_BONES, 1))


@dataclass
class Player:
    q_ref_world: np.ndarray  # (10, 4) about +Z
    q_bone_sensor: np.ndarray  # (10, 4)
    phi_rad: float

    def reading(self, q_true: np.ndarray) -> np.ndarray:
        """Readings (..., 10, 4) for true bone rotations (..., 10, 4)."""
        q = quat.multiply(quat.about_z(self.phi_rad), q_true)
        return quat.multiply(quat.multiply(self.q_ref_world, q), self.q_bone_sensor)

    def add_heading_drift(self, delta_rad: np.ndarray) -> None:
        self.q_ref_world = quat.multiply(quat.about_z(delta_rad), self.q_ref_world)


def make_player(
    rng: np.random.Generator,
    *,
    pelvis_shares_torso: bool = True,
    max_mount_deg: float = 45.0,
    max_phi_deg: float = 10.0,
) -> Player:
    heading = rng.uniform(0.0, 2.0 * np.pi, N_BONES)
    if pelvis_shares_torso:
        heading[BONE_INDEX["pelvis"]] = heading[BONE_INDEX["torso"]]
    else:
        # Independent, and far enough from the torso's that sharing would visibly fail.
        heading[BONE_INDEX["pelvis"]] = heading[BONE_INDEX["torso"]] + rng.uniform(
            np.radians(40.0), np.radians(320.0)
        )
    axis = rng.normal(size=(N_BONES, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    mount = quat.from_axis_angle(axis, rng.uniform(0.0, np.radians(max_mount_deg), N_BONES))
    phi = rng.uniform(-np.radians(max_phi_deg), np.radians(max_phi_deg))
    return Player(quat.about_z(heading), mount, float(phi))


def pose_truth(params: CalibrationParams, pose: str) -> np.ndarray:
    """True bone rotations (10, 4) of a named calibration pose, held perfectly."""
    if pose in ("attention", "attention_final", "heading"):
        return IDENT.copy()
    return ideal_rotations(params, pose)  # type: ignore[arg-type]


def random_test_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random bone rotations (n, 10, 4) up to 120 degrees about random axes."""
    axis = rng.normal(size=(n, N_BONES, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return quat.from_axis_angle(axis, rng.uniform(0.0, np.radians(120.0), (n, N_BONES)))
