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
