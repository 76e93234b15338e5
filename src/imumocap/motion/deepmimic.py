"""DeepMimic humanoid motion clips (real, motion-capture derived human motion) in our world frame.

A clip is JSON, ``{"Loop": "wrap" | "none", "Frames": [[44 numbers], ...]}``, one row a keyframe:
its duration, the root (pelvis) position and rotation, then each joint's rotation relative to its
parent link (quaternions ``w, x, y, z``; knees and elbows as hinge angles about the joint's local
z). The rig (``humanoid.urdf``) is loaded at a 0.25 scale. Its rest pose (every rotation identity)
is arms hanging at the sides, facing forward: our attention pose, so the world link rotations are
the bone rotations ``q_world_bone`` directly.

Frames: DeepMimic is Y up, +X forward, +Z to the character's right. Ours is Z up, +Y forward,
+X right, so ``x = z_dm``, ``y = x_dm``, ``z = y_dm``: a proper rotation ``C`` (det +1), under
which a quaternion converts as ``C q C*``, i.e. its vector part is permuted the same way.

The shipped clips (walk, run, kick, punch, jump) and rig come from the pybullet 3.2.7 wheel
(``pybullet_data``, zlib licence), which took them from the DeepMimic project; see
``imumocap/data/motions/README.md``.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imumocap.bones import BONE_INDEX, N_BONES
from imumocap.errors import ImuMocapError, ParseError, RecordingError
from imumocap.geometry import quat
from imumocap.resources import package_data
from imumocap.skeleton.model import Skeleton

Array = NDArray[np.float64]

#: The clips shipped with imumocap (``shipped_clip(name)``).
SHIPPED_CLIPS: tuple[str, ...] = ("walk", "run", "kick", "punch", "jump")

#: Global scale the DeepMimic environment loads ``humanoid.urdf`` with.
RIG_SCALE = 0.25

_FRAME_WIDTH = 44
# Column of each field in a keyframe row (see ../README of the clips).
_ROOT_POS = slice(1, 4)
_ROOT_ROT = slice(4, 8)
_CHEST = slice(8, 12)
_HIP_R, _KNEE_R = slice(16, 20), 20
_SHOULDER_R, _ELBOW_R = slice(25, 29), 29
_HIP_L, _KNEE_L = slice(30, 34), 34
_SHOULDER_L, _ELBOW_L = slice(39, 43), 43

# Tolerance on the norm of a clip's quaternions before they are normalised. Some stretches of the
# shipped clips were blended component-wise and never renormalised (kick: the right hip drops to
# norm 0.58 over frames 16-35; punch: the neck to 0.92); normalising recovers a smooth rotation.
# A zero or wildly scaled quaternion is a broken file.
_CLIP_NORM_TOLERANCE = 0.5


class MotionError(ImuMocapError, ValueError):
    """A motion operation was asked for something the clip cannot do (e.g. loop a one-shot)."""


def vector_from_dm(v_dm: Array) -> Array:
    """DeepMimic (Y up, +X forward, +Z right) vectors (..., 3) to our world (Z up, +Y forward)."""
    v = np.asarray(v_dm, dtype=np.float64)
    return v[..., [2, 0, 1]]


def quat_from_dm(q_dm: Array) -> Array:
    """DeepMimic rotations (..., 4) ``(w, x, y, z)`` to our world: ``C q C*``."""
    q = np.asarray(q_dm, dtype=np.float64)
    return q[..., [0, 3, 1, 2]]


@dataclass(frozen=True, eq=False)
class Motion:
    """A clip in our world frame.

    Attributes
    ----------
    t_s : ndarray (T,)
        Keyframe times, seconds from the first keyframe, increasing.
    q_world_bone : ndarray (T, 10, 4)
        Bone rotations away from the attention (rig rest) pose, unit ``(w, x, y, z)``.
    p_world_root : ndarray (T, 3)
        Root (hip centre) position, metres, Z up.
    name : str
    loop : bool
        True for a cyclic ("wrap") clip that :func:`loop` can repeat.
    """

    t_s: Array
    q_world_bone: Array
    p_world_root: Array
    name: str
    loop: bool

    def __post_init__(self) -> None:
        n = np.shape(self.t_s)[0] if np.ndim(self.t_s) == 1 else -1
        if n < 1 or np.shape(self.q_world_bone) != (n, N_BONES, 4):
            raise MotionError(
                f"Motion needs t_s (T,) and q_world_bone (T, 10, 4), got {np.shape(self.t_s)} "
                f"and {np.shape(self.q_world_bone)}"
            )
        if np.shape(self.p_world_root) != (n, 3):
            raise MotionError(
                f"Motion needs p_world_root ({n}, 3), got {np.shape(self.p_world_root)}"
            )

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def shipped_clip(name: str) -> Path:
    """Path of a shipped clip (:data:`SHIPPED_CLIPS`) or, with ``name="humanoid.urdf"``, of
    the rig."""
    if name == "humanoid.urdf":
        return package_data("motions", name)
    if name not in SHIPPED_CLIPS:
        raise MotionError(f"no shipped clip {name!r}; shipped: {', '.join(SHIPPED_CLIPS)}")
    return package_data("motions", f"{name}.json")


def _hinge(angle_rad: Array) -> Array:
    """Rotation about the joint's local z (DeepMimic frame) by ``angle_rad``."""
    half = 0.5 * angle_rad
    z = np.zeros_like(half)
    return np.stack((np.cos(half), z, z, np.sin(half)), axis=-1)


def load_deepmimic(path: str | os.PathLike[str]) -> Motion:
    """Read a DeepMimic clip and convert it to our world frame and bones.

    World link rotations are products down the rig's chain (root * chest, root * hip * knee,
    root * chest * shoulder * elbow); neck and ankles have no sensor bone and are dropped.

    Raises
    ------
    RecordingError
        The file is missing, not JSON, or not a DeepMimic clip (a one-line message).
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such motion clip") from None
    except OSError as e:
        raise RecordingError(f"{p}: cannot read: {e.strerror}") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RecordingError(f"{p}: not a JSON motion clip ({e.__class__.__name__})") from None
    if not isinstance(data, dict) or "Frames" not in data:
        raise RecordingError(f"{p}: not a DeepMimic clip (no 'Frames' list)")
    loop_mode = data.get("Loop", "none")
    if loop_mode not in ("wrap", "none"):
        raise RecordingError(f"{p}: Loop must be 'wrap' or 'none', got {loop_mode!r}")
    try:
        frames = np.array(data["Frames"], dtype=np.float64)
    except (TypeError, ValueError):
        raise RecordingError(f"{p}: Frames must be rows of {_FRAME_WIDTH} numbers") from None
    if frames.ndim != 2 or frames.shape[1] != _FRAME_WIDTH or frames.shape[0] < 2:
        raise RecordingError(
            f"{p}: Frames must be at least 2 rows of {_FRAME_WIDTH} numbers, got shape "
            f"{frames.shape}"
        )
    if not np.all(np.isfinite(frames)):
        row = int(np.argwhere(~np.isfinite(frames))[0, 0])
        raise RecordingError(f"{p}: keyframe {row} has a NaN or infinite value")
    duration = frames[:-1, 0]
    if np.any(duration <= 0.0):
        row = int(np.argmax(duration <= 0.0))
        raise RecordingError(f"{p}: keyframe {row} has a non-positive duration {duration[row]}")

    def q_of(cols: slice, what: str) -> Array:
        q = frames[:, cols]
        n = np.linalg.norm(q, axis=1)
        bad = np.abs(n - 1.0) > _CLIP_NORM_TOLERANCE
        if np.any(bad):
            row = int(np.argmax(bad))
            raise RecordingError(
                f"{p}: keyframe {row}: {what} rotation is not a unit quaternion (norm {n[row]:.6g})"
            )
        return q / n[:, None]

    mul = quat.multiply
    root = q_of(_ROOT_ROT, "root")
    chest = mul(root, q_of(_CHEST, "chest"))
    thigh_r = mul(root, q_of(_HIP_R, "right hip"))
    thigh_l = mul(root, q_of(_HIP_L, "left hip"))
    arm_r = mul(chest, q_of(_SHOULDER_R, "right shoulder"))
    arm_l = mul(chest, q_of(_SHOULDER_L, "left shoulder"))
    world_dm = {
        "pelvis": root,
        "torso": chest,
        "upper_arm_l": arm_l,
        "upper_arm_r": arm_r,
        "forearm_l": mul(arm_l, _hinge(frames[:, _ELBOW_L])),
        "forearm_r": mul(arm_r, _hinge(frames[:, _ELBOW_R])),
        "thigh_l": thigh_l,
        "thigh_r": thigh_r,
        "shin_l": mul(thigh_l, _hinge(frames[:, _KNEE_L])),
        "shin_r": mul(thigh_r, _hinge(frames[:, _KNEE_R])),
    }
    q_dm = np.empty((frames.shape[0], N_BONES, 4))
    for bone, q in world_dm.items():
        q_dm[:, BONE_INDEX[bone]] = q
    q_world_bone = quat.canonical(quat_from_dm(q_dm))
    t_s = np.concatenate(([0.0], np.cumsum(duration)))
    return Motion(
        t_s=t_s,
        q_world_bone=q_world_bone,
        p_world_root=vector_from_dm(frames[:, _ROOT_POS]),
        name=p.stem,
        loop=loop_mode == "wrap",
    )


def resample(motion: Motion, rate_hz: float) -> Motion:
    """The motion at a fixed rate from its first keyframe time (slerp for rotations, linear for
    the root), up to and including its last keyframe time when it falls on the grid."""
    if not (np.isfinite(rate_hz) and rate_hz > 0.0):
        raise MotionError(f"rate_hz must be positive, got {rate_hz!r}")
    t0 = float(motion.t_s[0])
    n = int(np.floor(motion.duration_s * rate_hz + 1e-9)) + 1
    t_new = t0 + np.arange(n) / float(rate_hz)
    k = np.clip(np.searchsorted(motion.t_s, t_new, side="right") - 1, 0, len(motion) - 2)
    span = motion.t_s[k + 1] - motion.t_s[k]
    u = np.clip((t_new - motion.t_s[k]) / span, 0.0, 1.0)
    q = quat.slerp(motion.q_world_bone[k], motion.q_world_bone[k + 1], u[:, None])
    p = motion.p_world_root[k] + u[:, None] * (motion.p_world_root[k + 1] - motion.p_world_root[k])
    return Motion(t_new - t0, q, p, motion.name, motion.loop)


def close_cycle(motion: Motion) -> Motion:
    """Make a cyclic clip's last keyframe repeat its first (up to the root's travel).

    The DeepMimic cycles do not close exactly (walk: 18 degrees at the right arm between
    the last and the first keyframe, 7 degrees of pelvis heading). Each bone's mismatch
    ``delta = q_first q_last*`` is removed progressively over the cycle: ``q(t) <- slerp(1,
    delta, t / period) q(t)``, so the seam of a looped clip is continuous. The root's vertical
    mismatch is spread the same way; its horizontal travel is kept.
    """
    q = motion.q_world_bone
    delta = quat.multiply(q[0], quat.conjugate(q[-1]))  # (10, 4)
    u = (motion.t_s - motion.t_s[0]) / motion.duration_s  # (T,)
    ident = np.broadcast_to(quat.IDENTITY, delta.shape)
    corr = quat.slerp(ident[None], delta[None], u[:, None])  # (T, 10, 4)
    q_new = quat.canonical(quat.multiply(corr, q))
    p = motion.p_world_root.copy()
    p[:, 2] += u * (p[0, 2] - p[-1, 2])
    return Motion(motion.t_s.copy(), q_new, p, motion.name, motion.loop)


def loop(motion: Motion, n: int, close: bool = True) -> Motion:
    """Repeat a cyclic ("wrap") clip ``n`` times, each cycle continuing from where the previous
    one ended: shifted by the root's horizontal travel over a cycle.

    With ``close`` (default) the cycle is first closed (:func:`close_cycle`), so the pose and the
    heading are continuous across seams and each cycle starts with the previous cycle's end
    heading. The result has ``n * (T - 1) + 1`` frames (the last keyframe of a cycle is the first
    of the next).
    """
    if not motion.loop:
        raise MotionError(f"clip {motion.name!r} is not cyclic (Loop is 'none'); cannot loop it")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise MotionError(f"loop count must be a positive whole number, got {n!r}")
    m = close_cycle(motion) if close else motion
    step = m.p_world_root[-1] - m.p_world_root[0]
    step[2] = 0.0
    body = slice(0, len(m) - 1)
    k = np.repeat(np.arange(n), len(m) - 1)
    t_rel = m.t_s - m.t_s[0]
    t = np.concatenate((np.tile(t_rel[body], n) + k * m.duration_s, [n * m.duration_s]))
    q = np.concatenate((np.tile(m.q_world_bone[body], (n, 1, 1)), m.q_world_bone[-1:]))
    p = np.concatenate(
        (
            np.tile(m.p_world_root[body], (n, 1)) + k[:, None] * step,
            m.p_world_root[-1:] + (n - 1) * step,
        )
    )
    return Motion(t + m.t_s[0], q, p, m.name, m.loop)


def _xyz(el: ET.Element | None, what: str, where: Path) -> Array:
    if el is None:
        raise ParseError(f"{where}: rig has no {what}")
    try:
        v = np.array([float(s) for s in el.get("xyz", "").split()])
    except ValueError:
        raise ParseError(f"{where}: {what} xyz is not three numbers") from None
    if v.shape != (3,):
        raise ParseError(f"{where}: {what} xyz is not three numbers")
    return v


def skeleton_from_rig(
    urdf_path: str | os.PathLike[str] | None = None, scale: float = RIG_SCALE
) -> Skeleton:
    """The :class:`Skeleton` with the DeepMimic rig's proportions (default: the shipped rig).

    Bone vectors are the urdf joint origins (times ``scale``) converted to our frame. The ankle
    height is the depth of the bottom of the foot box below the ankle joint, the foot length
    the box's length, the hand length the wrist sphere's diameter and the height the top of the
    head sphere above the floor in the rest pose.
    """
    p = Path(urdf_path) if urdf_path is not None else shipped_clip("humanoid.urdf")
    try:
        # The pybullet copy of the rig ends in a NUL byte, which XML parsers reject.
        root = ET.fromstring(p.read_bytes().rstrip(b"\x00 \t\r\n"))
    except FileNotFoundError:
        raise RecordingError(f"{p}: no such rig file") from None
    except OSError as e:
        raise RecordingError(f"{p}: cannot read: {e.strerror}") from e
    except ET.ParseError as e:
        raise ParseError(f"{p}: not a readable urdf ({e})") from None
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {link.get("name"): link for link in root.iter("link")}

    def origin(joint: str) -> Array:
        j = joints.get(joint)
        el = j.find("origin") if j is not None else None
        return vector_from_dm(_xyz(el, f"joint {joint!r} origin", p) * scale)

    def collision(link: str, shape: str) -> tuple[Array, ET.Element]:
        lk = links.get(link)
        col = lk.find("collision") if lk is not None else None
        geo = col.find(f"geometry/{shape}") if col is not None else None
        if col is None or geo is None:
            raise ParseError(f"{p}: rig link {link!r} has no {shape} collision geometry")
        return _xyz(col.find("origin"), f"link {link!r} collision origin", p) * scale, geo

    lengths = {
        "pelvis": origin("chest"),
        "torso": origin("neck"),
        "upper_arm_l": origin("left_elbow"),
        "upper_arm_r": origin("right_elbow"),
        "forearm_l": origin("left_wrist"),
        "forearm_r": origin("right_wrist"),
        "thigh_l": origin("left_knee"),
        "thigh_r": origin("right_knee"),
        "shin_l": origin("left_ankle"),
        "shin_r": origin("right_ankle"),
    }
    attach = {
        "upper_arm_l": origin("left_shoulder"),
        "upper_arm_r": origin("right_shoulder"),
        "thigh_l": origin("left_hip"),
        "thigh_r": origin("right_hip"),
    }
    try:
        foot_centre, box = collision("right_ankle", "box")
        size = np.array([float(s) for s in box.get("size", "").split()]) * scale
        _, wrist = collision("right_wrist", "sphere")
        hand = 2.0 * float(wrist.get("radius", "")) * scale
        head_centre, head = collision("neck", "sphere")
        head_top = head_centre[1] + float(head.get("radius", "")) * scale
    except ValueError:
        raise ParseError(f"{p}: rig collision geometry has a non-numeric size") from None
    if size.shape != (3,):
        raise ParseError(f"{p}: foot box size is not three numbers")
    # DeepMimic link frames: y up, x forward; the foot box hangs below the ankle joint.
    ankle_height = -(foot_centre[1] - 0.5 * size[1])
    leg = -(attach["thigh_l"][2] + lengths["thigh_l"][2] + lengths["shin_l"][2])
    height = ankle_height + leg + lengths["pelvis"][2] + lengths["torso"][2] + head_top
    return Skeleton.from_parts(
        lengths,
        attach,
        height_m=float(height),
        ankle_height_m=float(ankle_height),
        foot_length_m=float(size[0]),
        hand_length_m=hand,
    )
