"""Walking: real human motion (the DeepMimic walk, looped) fed to the solver as ideal sensor
rotations moves the avatar forward with planted feet that neither slide, sink nor float."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap.bones import JOINT_INDEX
from imumocap.motion.deepmimic import (
    load_deepmimic,
    loop,
    resample,
    shipped_clip,
    skeleton_from_rig,
)
from imumocap.skeleton.params import SolverParams
from imumocap.skeleton.pose import PLANTED_LEFT
from imumocap.skeleton.solver import FootAnchoredSolver, forward_kinematics, solve_batch

N_FRAMES = 10_000
ANKLES = [JOINT_INDEX["ankle_l"], JOINT_INDEX["ankle_r"]]


@pytest.fixture(scope="module")
def rig():
    return skeleton_from_rig()


def looped(name: str, rate_hz: float, n_frames: int):
    m = resample(load_deepmimic(shipped_clip(name)), rate_hz)
    cycles = -(-(n_frames - 1) // (len(m) - 1))
    out = loop(m, cycles)
    return out.t_s[:n_frames], out.q_world_bone[:n_frames], out.p_world_root[:n_frames]


@pytest.fixture(scope="module")
def walk_10k(rig):
    t, q, p_root = looped("walk", 60.0, N_FRAMES)
    return t, q, p_root, solve_batch(rig, SolverParams(), t, q)


def planted_ankle(seq):
    p = seq.p_world_joint
    return p[np.arange(len(seq)), np.where(seq.planted == PLANTED_LEFT, ANKLES[0], ANKLES[1])]


def test_walk_moves_forward_by_roughly_the_clip_travel(walk_10k):
    _, _, p_root, seq = walk_10k
    travel = seq.p_world_joint[-1, 0] - seq.p_world_joint[0, 0]
    clip = p_root[-1] - p_root[0]
    assert clip[1] > 150.0  # 166 s of walking
    # Anchoring at the ankle (no toe roll-off) shortens each step a little: about 80% here.
    assert 0.7 * clip[1] < travel[1] < 1.05 * clip[1]
    # It walks straight ahead, not sideways (the clip's ankles roll a little sideways too).
    assert abs(travel[0]) < 0.05 * travel[1]
    # Both feet take turns: one plant per step, about 1.6 steps per second.
    switches = np.count_nonzero(np.diff(seq.planted))
    assert 0.8 * 2 * (N_FRAMES / 60 / 1.267) < switches < 1.2 * 2 * (N_FRAMES / 60 / 1.267)


def test_travel_shortfall_is_exactly_the_clips_ankle_roll(rig, walk_10k):
    # Horizontally, solver root - clip root = held anchor - the clip's own planted ankle, and a
    # switch re-anchors at the clip's new planted ankle; so the shortfall is the sum over frames of
    # how far the clip moves the foot that was planted at the frame before (heel rise and toe
    # roll move the real ankle while the foot is down).
    _, q, p_root, seq = walk_10k
    clip = forward_kinematics(rig, q, p_root)
    idx = np.where(seq.planted == PLANTED_LEFT, ANKLES[0], ANKLES[1])[:-1]
    t = np.arange(len(seq) - 1)
    roll = np.sum(clip[t + 1, idx, :2] - clip[t, idx, :2], axis=0)
    solver = seq.p_world_joint[-1, 0, :2] - seq.p_world_joint[0, 0, :2]
    np.testing.assert_allclose(solver, (p_root[-1, :2] - p_root[0, :2]) - roll, atol=1e-6)
    assert roll[1] > 0.1 * (p_root[-1, 1] - p_root[0, 1])  # the roll is real, not zero


def test_planted_foot_does_not_slide(walk_10k):
    *_, seq = walk_10k
    a = planted_ankle(seq)
    same = seq.planted[1:] == seq.planted[:-1]
    slide = np.linalg.norm(a[1:, :2] - a[:-1, :2], axis=1)[same]
    assert slide.size > 0.9 * N_FRAMES
    assert slide.max() < 1e-3


def test_lowest_ankle_stays_on_the_floor_for_10000_frames(rig, walk_10k):
    *_, seq = walk_10k
    lowest = seq.p_world_joint[:, ANKLES, 2].min(axis=1)
    assert len(seq) == N_FRAMES
    np.testing.assert_array_less(np.abs(lowest - rig.ankle_height_m), 0.01)
    # No slow drift either: the last thousand frames sit as close as the first thousand.
    err = np.abs(lowest - rig.ankle_height_m)
    assert err[-1000:].mean() < err[:1000].mean() + 1e-4


def test_live_solver_walks_the_same_path(rig, walk_10k):
    _, q, _, seq = walk_10k
    solver = FootAnchoredSolver(rig, SolverParams())
    p = np.array([solver.step(q[i]).p_world_joint for i in range(2000)])
    assert np.max(np.abs(p - seq.p_world_joint[:2000])) <= 1e-9


def test_run_keeps_a_foot_on_the_floor(rig):
    # Running has flight phases the solver cannot show (paper IV.F.2), but it must not sink.
    t, q, _ = looped("run", 60.0, 3000)
    seq = solve_batch(rig, SolverParams(), t, q)
    lowest = seq.p_world_joint[:, ANKLES, 2].min(axis=1)
    np.testing.assert_array_less(np.abs(lowest - rig.ankle_height_m), 0.02)
    assert seq.p_world_joint[-1, 0, 1] - seq.p_world_joint[0, 0, 1] > 20.0


# --- the rolling-foot contact (contact="rocker") ------------------------------------------

ROCKER = SolverParams(contact="rocker")


@pytest.fixture(scope="module")
def walk_10k_rocker(rig, walk_10k):
    t, q, _, _ = walk_10k
    return solve_batch(rig, ROCKER, t, q)


def rocker_lowest_points(rig, seq):
    from imumocap.bones import BONE_INDEX
    from imumocap.geometry import quat
    from imumocap.skeleton.solver import rocker_geometry

    radius, offset = rocker_geometry(rig, ROCKER)
    shins = [BONE_INDEX["shin_l"], BONE_INDEX["shin_r"]]
    c = seq.p_world_joint[:, ANKLES] + quat.rotate(seq.q_world_bone[:, shins], offset)
    return c - [0.0, 0.0, radius]


def test_rocker_walk_covers_the_clip_travel(walk_10k, walk_10k_rocker):
    _, _, p_root, ankle = walk_10k
    seq = walk_10k_rocker
    clip = p_root[-1] - p_root[0]
    travel = seq.p_world_joint[-1, 0] - seq.p_world_joint[0, 0]
    ankle_travel = ankle.p_world_joint[-1, 0] - ankle.p_world_joint[0, 0]
    # The rolling foot recovers the heel-to-toe roll the ankle anchor loses (about 20%):
    # measured 1.8% long over 166 s at 60 Hz with the default radius (0.3 leg length; the
    # ankle anchor: 23% short).
    assert 0.96 * clip[1] < travel[1] < 1.04 * clip[1]
    assert travel[1] > ankle_travel[1] + 0.15 * clip[1]
    assert abs(travel[0]) < 0.05 * travel[1]
    switches = np.count_nonzero(np.diff(seq.planted))
    assert 0.8 * 2 * (N_FRAMES / 60 / 1.267) < switches < 1.2 * 2 * (N_FRAMES / 60 / 1.267)


def test_rocker_lowest_sphere_point_stays_on_the_floor(rig, walk_10k_rocker):
    low = rocker_lowest_points(rig, walk_10k_rocker)
    lowest = low[:, :, 2].min(axis=1)
    np.testing.assert_array_less(np.abs(lowest), 0.005)
    err = np.abs(lowest)
    assert err[-1000:].mean() < err[:1000].mean() + 1e-4
    # The ankles ride a little higher than with the ankle anchor (the sphere lifts the ankle as
    # the shin tilts), never below their flat-foot height.
    ankle_low = walk_10k_rocker.p_world_joint[:, ANKLES, 2].min(axis=1)
    assert ankle_low.min() > rig.ankle_height_m - 0.005
    assert ankle_low.max() < rig.ankle_height_m + 0.03


def test_rocker_planted_contact_moves_only_by_rolling(rig, walk_10k, walk_10k_rocker):
    # While a foot stays planted its sphere's floor point moves exactly as far as its shin's
    # rotation rolls it (delta_phi x R z_up) and no more: the sphere never slides.
    from imumocap.bones import BONE_INDEX
    from imumocap.geometry import quat
    from imumocap.skeleton.solver import rocker_geometry

    seq = walk_10k_rocker
    radius, _ = rocker_geometry(rig, ROCKER)
    low = rocker_lowest_points(rig, seq)
    k = np.arange(len(seq) - 1)
    side = seq.planted[:-1]
    same = seq.planted[1:] == side
    step = (low[k + 1, side] - low[k, side])[same]
    shin = seq.q_world_bone[:, [BONE_INDEX["shin_l"], BONE_INDEX["shin_r"]]]
    dphi = quat.to_rotvec(quat.multiply(shin[k + 1, side], quat.conjugate(shin[k, side])))[same]
    np.testing.assert_allclose(step[:, :2], np.cross(dphi, [0, 0, radius])[:, :2], atol=1e-9)
    assert np.abs(step[:, 1]).max() > 1e-3  # it really rolls


def test_live_rocker_walks_the_same_path(rig, walk_10k, walk_10k_rocker):
    _, q, _, _ = walk_10k
    solver = FootAnchoredSolver(rig, ROCKER)
    p = np.array([solver.step(q[i]).p_world_joint for i in range(2000)])
    assert np.max(np.abs(p - walk_10k_rocker.p_world_joint[:2000])) <= 1e-9
