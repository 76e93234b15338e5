"""BVH export: Euler convention, axes, and round trips through independent readers (bvhio,
assimp, Blender)."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imumocap.bones import JOINT_INDEX
from imumocap.config import Config
from imumocap.errors import ImuMocapError
from imumocap.eval import pipeline
from imumocap.eval.simulate import ErrorModel, simulate
from imumocap.geometry import quat
from imumocap.io import bvh
from imumocap.motion.deepmimic import load_deepmimic, loop, shipped_clip, skeleton_from_rig
from imumocap.skeleton.model import Skeleton
from imumocap.skeleton.pose import PoseSequence


def test_euler_zxy_matches_scipy_intrinsic_zxy():
    rng = np.random.default_rng(0)
    q = quat.random(rng, (500,))
    m = quat.to_matrix(q)
    zxy = bvh.euler_zxy_from_matrix(m)
    ref = Rotation.from_matrix(m).as_euler("ZXY")
    np.testing.assert_allclose(bvh.matrix_from_euler_zxy(zxy), m, atol=1e-12)
    np.testing.assert_allclose(bvh.matrix_from_euler_zxy(ref), m, atol=1e-12)
    np.testing.assert_allclose(zxy, ref, atol=1e-9)


def test_euler_zxy_gimbal_lock_still_reconstructs():
    for x in (np.pi / 2, -np.pi / 2):
        m = bvh.matrix_from_euler_zxy(np.array([0.3, x, -0.7]))
        zxy = bvh.euler_zxy_from_matrix(m)
        assert zxy[2] == 0.0
        np.testing.assert_allclose(bvh.matrix_from_euler_zxy(zxy), m, atol=1e-9)


def test_world_to_bvh_axes():
    m = bvh.M_BVH_WORLD
    assert np.linalg.det(m) == pytest.approx(1.0)
    np.testing.assert_allclose(m @ [0, 0, 1], [0, 1, 0])  # up is BVH +Y
    np.testing.assert_allclose(m @ [0, 1, 0], [0, 0, 1])  # facing the screen is BVH +Z
    v = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(quat.rotate(bvh.Q_BVH_WORLD, v), m @ v, atol=1e-12)


@pytest.fixture(scope="module")
def solved():
    """A solved simulated walk (default error model) on the rig skeleton."""
    motion = loop(load_deepmimic(shipped_clip("walk")), 2)
    sim = simulate(motion, ErrorModel(seed=11))
    return pipeline.solve_stream(sim.to_recording(), Config(), skeleton_from_rig())


def _bvhio_positions(path, frames):
    """Joint and End Site positions from bvhio's own forward kinematics, BVH axes."""
    import bvhio

    container = bvhio.readAsBvh(str(path))
    ends = {j.Name: j.EndSite for j, _, _ in container.Root.layout() if not j.Children}
    root = bvhio.readAsHierarchy(str(path))
    joints = {j.Name: j for j, _, _ in root.layout()}
    root.loadRestPose()
    # bvhio re-orients joint spaces: take each End Site into its joint's space at rest.
    local_end = {n: joints[n].pointToLocal(joints[n].PositionWorld + e) for n, e in ends.items()}
    out = []
    for f in frames:
        root.loadPose(f)
        pos = {n: np.array(j.PositionWorld) for n, j in joints.items()}
        for n, p_local in local_end.items():
            pos[n + "_end"] = np.array(joints[n].pointToWorld(p_local))
        out.append(pos)
    return container, out


@pytest.mark.parametrize("units", ["m", "cm"])
def test_bvhio_round_trip_joint_positions_within_1mm(tmp_path, solved, units):
    path = tmp_path / "walk.bvh"
    seq = solved.poses
    bvh.write_bvh(path, seq, solved.skeleton.rest_joints(), units=units)
    frames = list(range(0, len(seq), 37))
    container, positions = _bvhio_positions(path, frames)
    assert container.FrameCount == len(seq)
    assert container.FrameTime == pytest.approx(1.0 / solved.rate_hz, abs=1e-7)
    scale = 100.0 if units == "cm" else 1.0
    worst = 0.0
    for f, pos in zip(frames, positions, strict=True):
        for name, joint in bvh.JOINT_OF.items():
            if joint == "head":
                continue
            p_world = bvh.M_BVH_WORLD.T @ pos[name] / scale
            worst = max(
                worst, float(np.linalg.norm(p_world - seq.p_world_joint[f, JOINT_INDEX[joint]]))
            )
    assert worst <= 1e-3
    # All 14 joints but the internal spine base are checked; the spine is the torso joint.
    assert {bvh.JOINT_OF[n] for n in bvh.JOINT_OF} >= set(JOINT_INDEX) - {"spine"}


def test_hierarchy_names_and_channels(tmp_path, solved):
    text = bvh.format_bvh(solved.poses, solved.skeleton.rest_joints())
    assert text.startswith("HIERARCHY\nROOT pelvis\n")
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in text
    assert text.count("CHANNELS 3 Zrotation Xrotation Yrotation") == len(bvh.HIERARCHY) - 1
    assert text.count("End Site") == 5  # head, two hands, two feet
    n_values = len(text.split("MOTION\n", 1)[1].splitlines()[2].split())
    assert n_values == 6 + 3 * (len(bvh.HIERARCHY) - 1)


def test_read_bvh_motion_recovers_rotations_and_skeleton(tmp_path):
    motion = load_deepmimic(shipped_clip("walk"))
    rig = skeleton_from_rig()
    from imumocap.skeleton.solver import forward_kinematics

    pj = forward_kinematics(rig, motion.q_world_bone, motion.p_world_root)
    seq = PoseSequence(motion.t_s, motion.q_world_bone, pj, np.zeros(len(motion), np.int8))
    path = bvh.write_bvh(tmp_path / "w.bvh", seq, rig.rest_joints(), units="cm")
    back, skel = bvh.read_bvh_motion(path)
    # 6-decimal degrees in the file: about 1e-5 deg of rounding.
    quat.assert_quat_close(back.q_world_bone, motion.q_world_bone, np.radians(1e-4))
    np.testing.assert_allclose(back.p_world_root, motion.p_world_root, atol=1e-6)
    np.testing.assert_allclose(skel.length_m, rig.length_m, atol=1e-6)
    np.testing.assert_allclose(skel.base_offset_m, rig.base_offset_m, atol=1e-6)


def test_bad_input_is_a_user_error(tmp_path, solved):
    with pytest.raises(ImuMocapError, match="units"):
        bvh.format_bvh(solved.poses, solved.skeleton.rest_joints(), units="ft")
    with pytest.raises(ImuMocapError, match="rest joints"):
        bvh.format_bvh(solved.poses, np.zeros((3, 3)))
    with pytest.raises(ImuMocapError, match="cannot write"):
        bvh.write_bvh(tmp_path / "no" / "dir.bvh", solved.poses, solved.skeleton.rest_joints())
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT x\n{\n")
    with pytest.raises(ImuMocapError):
        bvh.read_bvh_motion(bad)


@pytest.mark.skipif(shutil.which("assimp") is None, reason="assimp (assimp-utils) not installed")
def test_assimp_reads_the_export(tmp_path):
    skel = Skeleton.from_body()
    rng = np.random.default_rng(2)
    q = quat.from_rotvec(rng.normal(0.0, 0.3, (50, 10, 3)))
    from imumocap.skeleton.solver import solve_batch

    seq = solve_batch(skel, None, np.arange(50) / 100.0, q)
    path = bvh.write_bvh(tmp_path / "a.bvh", seq, skel.rest_joints())
    out = subprocess.run(["assimp", "info", str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    fields = {}
    for line in out.stdout.splitlines():
        key, sep, value = line.partition(":")
        if sep and value.strip().isdigit():
            fields[key.strip()] = int(value.strip())
    assert fields["Animations"] == 1
    assert fields["Animation Channels"] == len(bvh.HIERARCHY)
    assert fields["Nodes"] == len(bvh.HIERARCHY) + 5  # joints plus the five End Sites


def test_blender_imports_the_export(tmp_path, solved):
    bpy = pytest.importorskip("bpy")
    path = bvh.write_bvh(tmp_path / "b.bvh", solved.poses, solved.skeleton.rest_joints())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(path))
    arm = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arm) == 1
    names = {b.name for b in arm[0].data.bones}
    assert {bj.name for bj in bvh.HIERARCHY} <= names
    action = arm[0].animation_data.action
    assert (
        action is not None
        and action.frame_range[1] - action.frame_range[0] >= len(solved.poses) - 2
    )
