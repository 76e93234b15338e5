"""DeepMimic clips in our world frame: basis change, chain products, rig proportions, resampling,
looping, and one-line errors for bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imumocap.bones import BONE_INDEX
from imumocap.errors import ImuMocapError, ParseError, RecordingError
from imumocap.geometry import quat
from imumocap.motion.deepmimic import (
    SHIPPED_CLIPS,
    Motion,
    MotionError,
    close_cycle,
    load_deepmimic,
    loop,
    quat_from_dm,
    resample,
    shipped_clip,
    skeleton_from_rig,
    vector_from_dm,
)
from imumocap.skeleton.solver import forward_kinematics


@pytest.fixture(scope="module")
def walk():
    return load_deepmimic(shipped_clip("walk"))


@pytest.fixture(scope="module")
def raw_walk():
    return np.array(json.loads(shipped_clip("walk").read_text())["Frames"])


def test_basis_change_is_a_proper_rotation_and_converts_rotations():
    c = vector_from_dm(np.eye(3)).T  # columns: images of the DeepMimic axes
    assert np.linalg.det(c) == pytest.approx(1.0)
    # DeepMimic up (+Y) is our up (+Z), forward (+X) our +Y, right (+Z) our +X.
    np.testing.assert_array_equal(vector_from_dm([0, 1, 0]), [0, 0, 1])
    np.testing.assert_array_equal(vector_from_dm([1, 0, 0]), [0, 1, 0])
    np.testing.assert_array_equal(vector_from_dm([0, 0, 1]), [1, 0, 0])
    rng = np.random.default_rng(0)
    q = quat.random(rng, (100,))
    v = rng.normal(size=(100, 3))
    np.testing.assert_allclose(
        quat.rotate(quat_from_dm(q), vector_from_dm(v)),
        vector_from_dm(quat.rotate(q, v)),
        atol=1e-14,
    )


def test_all_shipped_clips_load(walk):
    for name in SHIPPED_CLIPS:
        m = load_deepmimic(shipped_clip(name))
        assert m.name == name
        assert m.q_world_bone.shape == (len(m), 10, 4)
        assert np.all(np.diff(m.t_s) > 0) and m.t_s[0] == 0.0
        np.testing.assert_allclose(np.linalg.norm(m.q_world_bone, axis=-1), 1.0, atol=1e-12)
    assert walk.loop and not load_deepmimic(shipped_clip("kick")).loop
    assert len(walk) == 39
    assert walk.duration_s == pytest.approx(38 * 0.033332, abs=1e-9)
    # The walk goes forward (+Y) 1.24 m per cycle with the pelvis 0.85 m up.
    np.testing.assert_allclose(walk.p_world_root[0], [0.0, 0.0, 0.847532], atol=1e-6)
    np.testing.assert_allclose(walk.p_world_root[-1], [0.0, 1.23859, 0.847532], atol=1e-5)


def test_world_rotations_are_products_down_the_chain(walk, raw_walk):
    f = raw_walk
    k = 7
    hip_r = f[k, 16:20]
    knee_r = np.array([np.cos(f[k, 20] / 2), 0, 0, np.sin(f[k, 20] / 2)])
    shin_dm = quat.multiply(quat.multiply(f[k, 4:8], hip_r), knee_r)
    quat.assert_quat_close(walk.q_world_bone[k, BONE_INDEX["shin_r"]], quat_from_dm(shin_dm), 1e-6)
    elbow_l = np.array([np.cos(f[k, 43] / 2), 0, 0, np.sin(f[k, 43] / 2)])
    fa_dm = quat.multiply(quat.multiply(quat.multiply(f[k, 4:8], f[k, 8:12]), f[k, 39:43]), elbow_l)
    quat.assert_quat_close(walk.q_world_bone[k, BONE_INDEX["forearm_l"]], quat_from_dm(fa_dm), 1e-6)


def test_walk_faces_forward_and_knees_bend_backward(walk, raw_walk):
    q = walk.q_world_bone
    facing = quat.rotate(q[:, BONE_INDEX["pelvis"]], [0.0, 1.0, 0.0])
    assert np.all(facing[:, 1] > 0.98)
    for side, col in (("r", 20), ("l", 34)):
        thigh, shin = q[:, BONE_INDEX[f"thigh_{side}"]], q[:, BONE_INDEX[f"shin_{side}"]]
        # A hinge: thigh-to-shin angle is the knee angle.
        np.testing.assert_allclose(
            quat.angle_between(thigh, shin), np.abs(raw_walk[:, col]), atol=1e-6
        )
        # The shin swings backward in the thigh's frame (ankle behind the knee).
        shin_in_thigh = quat.rotate(quat.conjugate(thigh), quat.rotate(shin, [0.0, 0.0, -1.0]))
        bent = np.abs(raw_walk[:, col]) > 0.3
        assert bent.sum() > 5 and np.all(shin_in_thigh[bent, 1] < 0.0)


def test_rig_rest_pose_matches_the_urdf_offsets():
    sk = skeleton_from_rig()
    s = 0.25
    rest = sk.rest_pose()
    j = rest.joint
    root = j("pelvis")
    # Offsets straight from humanoid.urdf's <origin xyz>, DeepMimic (x fwd, y up, z right) -> ours.
    np.testing.assert_allclose(j("hip_r") - root, [0.339548 * s, 0, 0], atol=1e-12)
    np.testing.assert_allclose(j("hip_l") - root, [-0.339548 * s, 0, 0], atol=1e-12)
    np.testing.assert_allclose(j("knee_r") - j("hip_r"), [0, 0, -1.686184 * s], atol=1e-12)
    np.testing.assert_allclose(j("ankle_l") - j("knee_l"), [0, 0, -1.639480 * s], atol=1e-12)
    np.testing.assert_allclose(j("spine") - root, [0, 0, 0.944604 * s], atol=1e-12)
    np.testing.assert_allclose(j("neck") - j("spine"), [0, 0, 0.895576 * s], atol=1e-12)
    np.testing.assert_allclose(
        j("shoulder_r") - j("spine"), [0.732440 * s, -0.096200 * s, 0.974000 * s], atol=1e-12
    )
    np.testing.assert_allclose(
        j("shoulder_l") - j("spine"), [-0.732440 * s, -0.096200 * s, 0.974000 * s], atol=1e-12
    )
    np.testing.assert_allclose(j("elbow_l") - j("shoulder_l"), [0, 0, -1.099152 * s], atol=1e-12)
    np.testing.assert_allclose(j("wrist_r") - j("elbow_r"), [0, 0, -1.035788 * s], atol=1e-12)
    # Foot box (0.708 x 0.22 x 0.36, centre 0.09 below the ankle): ankle 0.05 m above the floor.
    assert sk.ankle_height_m == pytest.approx((0.09 + 0.11) * s)
    assert j("ankle_r")[2] == pytest.approx(sk.ankle_height_m)
    assert sk.foot_length_m == pytest.approx(0.708 * s)
    assert sk.hand_length_m == pytest.approx(0.32 * s)
    assert 1.55 < sk.height_m < 1.7


def test_walk_clip_on_its_rig_keeps_the_feet_near_the_floor(walk):
    sk = skeleton_from_rig()
    p = forward_kinematics(sk, walk.q_world_bone, walk.p_world_root)
    lowest = p[:, [5, 6], 2].min(axis=1)
    # The clip's own root heights put the lower ankle 0-4 cm above its flat-foot height.
    assert np.all(lowest > sk.ankle_height_m - 0.005)
    assert np.all(lowest < sk.ankle_height_m + 0.04)


def test_resample_hits_keyframes_and_slerps_between(walk):
    r = resample(walk, 120.0)
    np.testing.assert_allclose(np.diff(r.t_s), 1 / 120.0, atol=1e-12)
    assert r.t_s[-1] <= walk.t_s[-1] + 1e-12 and r.t_s[-1] > walk.t_s[-1] - 1 / 120.0
    quat.assert_quat_close(r.q_world_bone[0], walk.q_world_bone[0], 1e-12)
    # A time between keyframes 3 and 4 is the slerp of them.
    t = r.t_s[13]
    k = int(np.searchsorted(walk.t_s, t, side="right") - 1)
    u = (t - walk.t_s[k]) / (walk.t_s[k + 1] - walk.t_s[k])
    expected = quat.slerp(walk.q_world_bone[k], walk.q_world_bone[k + 1], np.full(10, u))
    quat.assert_quat_close(r.q_world_bone[13], expected, 1e-12)
    p = walk.p_world_root[k] + u * (walk.p_world_root[k + 1] - walk.p_world_root[k])
    np.testing.assert_allclose(r.p_world_root[13], p, atol=1e-12)
    with pytest.raises(MotionError):
        resample(walk, 0.0)


def max_step_angle(q):
    return float(np.max(quat.angle_between(q[1:], q[:-1])))


def test_close_cycle_makes_the_last_keyframe_the_first(walk):
    c = close_cycle(walk)
    quat.assert_quat_close(c.q_world_bone[-1], walk.q_world_bone[0], 1e-9)
    quat.assert_quat_close(c.q_world_bone[0], walk.q_world_bone[0], 1e-12)
    # The correction is spread thinly: no frame-to-frame step grows by more than 1.5 degrees.
    assert max_step_angle(c.q_world_bone) < max_step_angle(walk.q_world_bone) + np.radians(1.5)


def test_loop_continues_the_root_travel_and_is_seamless(walk):
    n = 5
    m = loop(walk, n)
    per = len(walk) - 1
    assert len(m) == n * per + 1
    np.testing.assert_allclose(
        np.diff(m.t_s)[per - 1 :: per], walk.t_s[-1] - walk.t_s[-2], atol=1e-12
    )
    assert m.t_s[-1] == pytest.approx(n * walk.duration_s)
    step = walk.p_world_root[-1] - walk.p_world_root[0]
    for k in range(n + 1):
        np.testing.assert_allclose(
            m.p_world_root[k * per],
            walk.p_world_root[0] + k * np.array([step[0], step[1], 0.0]),
            atol=1e-12,
        )
    # No jump at the seams: consecutive frames differ no more than within the closed cycle.
    within = max_step_angle(close_cycle(walk).q_world_bone)
    assert max_step_angle(m.q_world_bone) <= within + 1e-9
    assert np.max(np.linalg.norm(np.diff(m.p_world_root, axis=0), axis=1)) < 0.06
    # Unclosed, the seam jumps (the raw clip does not close: 18 degrees at an arm).
    raw = loop(walk, 2, close=False)
    seam = quat.angle_between(raw.q_world_bone[per], raw.q_world_bone[per - 1])
    assert np.degrees(seam.max()) > 10.0


def test_loop_refuses_one_shot_clips_and_bad_counts(walk):
    with pytest.raises(MotionError, match="not cyclic"):
        loop(load_deepmimic(shipped_clip("kick")), 3)
    with pytest.raises(MotionError):
        loop(walk, 0)
    with pytest.raises(MotionError, match="no shipped clip"):
        shipped_clip("moonwalk")


def write(tmp_path, payload, name="clip.txt"):
    p = tmp_path / name
    p.write_text(payload if isinstance(payload, str) else json.dumps(payload))
    return p


GOOD_ROW = [0.0333, 0, 0.85, 0] + [1, 0, 0, 0] * 3 + [1, 0, 0, 0, 0.0] + [1, 0, 0, 0] * 2 + [0.0]
GOOD_ROW = GOOD_ROW + GOOD_ROW[16:30]


def test_a_minimal_clip_loads(tmp_path):
    assert len(GOOD_ROW) == 44
    m = load_deepmimic(write(tmp_path, {"Loop": "none", "Frames": [GOOD_ROW, GOOD_ROW]}))
    np.testing.assert_array_equal(m.q_world_bone, np.tile(quat.IDENTITY, (2, 10, 1)))
    np.testing.assert_array_equal(m.p_world_root, [[0, 0, 0.85], [0, 0, 0.85]])


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        ("{not json", "not a JSON motion clip"),
        ({"Loop": "wrap"}, "no 'Frames' list"),
        ({"Loop": "bounce", "Frames": [GOOD_ROW] * 2}, "Loop must be"),
        ({"Frames": [GOOD_ROW[:40]] * 2}, "rows of 44 numbers"),
        ({"Frames": [GOOD_ROW]}, "at least 2 rows"),
        ({"Frames": [GOOD_ROW, ["x"] * 44]}, "rows of 44 numbers"),
        (
            '{"Frames": [' + json.dumps(GOOD_ROW) + ", [NaN" + ", 0" * 43 + "]]}",
            "keyframe 1 has a NaN",
        ),
        ({"Frames": [[0.0, *GOOD_ROW[1:]], GOOD_ROW]}, "non-positive duration"),
        (
            {"Frames": [[*GOOD_ROW[:8], 2, 0, 0, 0, *GOOD_ROW[12:]], GOOD_ROW]},
            "chest rotation is not a unit",
        ),
        (
            {"Frames": [[*GOOD_ROW[:16], 0, 0, 0, 0, *GOOD_ROW[20:]], GOOD_ROW]},
            "right hip rotation",
        ),
    ],
)
def test_bad_clip_files_are_one_line_recording_errors(tmp_path, payload, message):
    p = write(tmp_path, payload)
    with pytest.raises(RecordingError, match=message) as info:
        load_deepmimic(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)
    assert isinstance(info.value, ImuMocapError)


def test_missing_clip_and_rig_are_recording_errors(tmp_path):
    with pytest.raises(RecordingError, match="no such motion clip"):
        load_deepmimic(tmp_path / "none.txt")
    with pytest.raises(RecordingError, match="no such rig file"):
        skeleton_from_rig(tmp_path / "none.urdf")


def test_bad_rigs_are_parse_errors(tmp_path):
    with pytest.raises(ParseError, match="not a readable urdf"):
        skeleton_from_rig(write(tmp_path, "<robot><joint", "a.urdf"))
    with pytest.raises(ParseError, match="no joint 'chest' origin"):
        skeleton_from_rig(write(tmp_path, "<robot></robot>", "b.urdf"))
    text = shipped_clip("humanoid.urdf").read_bytes().rstrip(b"\0").decode()
    broken = text.replace('xyz = "0.000000 -1.686184 0.000000"', 'xyz = "0 oops 0"', 1)
    with pytest.raises(ParseError, match="right_knee"):
        skeleton_from_rig(write(tmp_path, broken, "c.urdf"))


def test_motion_checks_its_shapes(walk):
    with pytest.raises(MotionError, match="q_world_bone"):
        Motion(walk.t_s, walk.q_world_bone[:-1], walk.p_world_root, "x", True)
    with pytest.raises(MotionError, match="p_world_root"):
        Motion(walk.t_s, walk.q_world_bone, walk.p_world_root[:, :2], "x", True)
