"""Pose CSV export: column layout and a write/read round trip."""

from __future__ import annotations

import numpy as np
import pytest

from imumocap.bones import BONES, JOINT_INDEX
from imumocap.errors import ImuMocapError
from imumocap.geometry import quat
from imumocap.io import posecsv
from imumocap.skeleton.model import Skeleton
from imumocap.skeleton.solver import solve_batch


@pytest.fixture()
def seq():
    rng = np.random.default_rng(4)
    q = quat.from_rotvec(rng.normal(0.0, 0.4, (25, 10, 3)))
    return solve_batch(Skeleton.from_body(), None, np.arange(25) / 60.0, q)


def test_header_layout():
    cols = posecsv.header()
    assert cols[0] == "t_s"
    assert cols[1:4] == ["pelvis_x", "pelvis_y", "pelvis_z"]
    assert cols[1 + 3 * 13 : 1 + 3 * 14] == ["wrist_r_x", "wrist_r_y", "wrist_r_z"]
    assert cols[43:47] == ["pelvis_qw", "pelvis_qx", "pelvis_qy", "pelvis_qz"]
    assert cols[-1] == "shin_r_qz"
    assert len(cols) == 1 + 3 * 14 + 4 * len(BONES)
    assert "spine_x" not in cols


def test_round_trip(tmp_path, seq):
    path = posecsv.write_pose_csv(tmp_path / "p.csv", seq)
    lines = path.read_text().splitlines()
    assert len(lines) == len(seq) + 1
    back = posecsv.read_pose_csv(path)
    np.testing.assert_allclose(back.t_s, seq.t_s, atol=1e-6)
    idx = [JOINT_INDEX[j] for j in posecsv.POSE_CSV_JOINTS]
    np.testing.assert_allclose(back.p_world_joint[:, idx], seq.p_world_joint[:, idx], atol=1e-6)
    np.testing.assert_allclose(back.q_world_bone, seq.q_world_bone, atol=1e-7)
    # Row 3, column wrist_l_z is the solved wrist height.
    col = posecsv.header().index("wrist_l_z")
    assert float(lines[4].split(",")[col]) == pytest.approx(
        seq.p_world_joint[3, JOINT_INDEX["wrist_l"], 2], abs=1e-6
    )


def test_errors_are_user_errors(tmp_path, seq):
    with pytest.raises(ImuMocapError, match="cannot write"):
        posecsv.write_pose_csv(tmp_path / "missing" / "p.csv", seq)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ImuMocapError, match="columns"):
        posecsv.read_pose_csv(bad)
