"""imumocap.skeleton: the body model and the foot-anchored solver (paper IV.F, Eq. 9-10)."""

from imumocap.skeleton.model import BodyParams, Skeleton
from imumocap.skeleton.params import SolverParams
from imumocap.skeleton.pose import PLANTED_LEFT, PLANTED_RIGHT, Pose, PoseSequence
from imumocap.skeleton.solver import FootAnchoredSolver, forward_kinematics, solve_batch

__all__ = [
    "PLANTED_LEFT",
    "PLANTED_RIGHT",
    "BodyParams",
    "FootAnchoredSolver",
    "Pose",
    "PoseSequence",
    "Skeleton",
    "SolverParams",
    "forward_kinematics",
    "solve_batch",
]
