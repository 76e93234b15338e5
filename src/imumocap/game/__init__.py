"""imumocap.game: the laser-target game of paper IV.G (pure, stepped with time and pose)."""

from imumocap.game.params import GameParams
from imumocap.game.targets import (
    V0_DOWN,
    ArmTest,
    ArmTests,
    Game,
    GameEvent,
    GameState,
    Piece,
    arm_test,
    arm_tests,
    pointing_vectors,
    target_directions,
)

__all__ = [
    "V0_DOWN",
    "ArmTest",
    "ArmTests",
    "Game",
    "GameEvent",
    "GameParams",
    "GameState",
    "Piece",
    "arm_test",
    "arm_tests",
    "pointing_vectors",
    "target_directions",
]
