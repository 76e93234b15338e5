"""Names of the ten sensor-mapped bones and the joints of the solved skeleton.

Every array indexed by bone or joint in imumocap uses the order of :data:`BONES` and
:data:`JOINTS`. A bone's rotation ``q_world_bone`` is its rotation away from the attention pose
(standing straight, arms hanging at the sides, facing +Y): identity means "as in attention".
"""

from __future__ import annotations

BONES: tuple[str, ...] = (
    "pelvis",
    "torso",
    "upper_arm_l",
    "upper_arm_r",
    "forearm_l",
    "forearm_r",
    "thigh_l",
    "thigh_r",
    "shin_l",
    "shin_r",
)
BONE_INDEX: dict[str, int] = {name: i for i, name in enumerate(BONES)}
N_BONES = len(BONES)

#: Joints (points) of the solved skeleton, world metres. The shin tip is the ankle, the torso tip
#: the neck, the pelvis tip the spine base (where the torso attaches).
JOINTS: tuple[str, ...] = (
    "pelvis",
    "hip_l",
    "hip_r",
    "knee_l",
    "knee_r",
    "ankle_l",
    "ankle_r",
    "neck",
    "shoulder_l",
    "shoulder_r",
    "elbow_l",
    "elbow_r",
    "wrist_l",
    "wrist_r",
    "spine",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}
N_JOINTS = len(JOINTS)

#: (base joint, tip joint) of each bone.
BONE_JOINTS: dict[str, tuple[str, str]] = {
    "pelvis": ("pelvis", "spine"),
    "torso": ("spine", "neck"),
    "upper_arm_l": ("shoulder_l", "elbow_l"),
    "upper_arm_r": ("shoulder_r", "elbow_r"),
    "forearm_l": ("elbow_l", "wrist_l"),
    "forearm_r": ("elbow_r", "wrist_r"),
    "thigh_l": ("hip_l", "knee_l"),
    "thigh_r": ("hip_r", "knee_r"),
    "shin_l": ("knee_l", "ankle_l"),
    "shin_r": ("knee_r", "ankle_r"),
}

#: Parent bone of each bone (the pelvis is the root).
PARENT: dict[str, str | None] = {
    "pelvis": None,
    "torso": "pelvis",
    "upper_arm_l": "torso",
    "upper_arm_r": "torso",
    "forearm_l": "upper_arm_l",
    "forearm_r": "upper_arm_r",
    "thigh_l": "pelvis",
    "thigh_r": "pelvis",
    "shin_l": "thigh_l",
    "shin_r": "thigh_r",
}


def side(bone: str) -> int:
    """-1 for the player's left, +1 for the right, 0 for the midline (pelvis, torso)."""
    if bone.endswith("_l"):
        return -1
    if bone.endswith("_r"):
        return 1
    return 0
