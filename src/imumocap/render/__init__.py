"""Rendering: the robot avatar, the room, the laser-target game and the HUD (moderngl).

Importing this package needs no GL: moderngl and glfw are imported only when a target or a
renderer is made. See ``docs/rendering.md``::

    from imumocap.render import Renderer, create_offscreen
    target = create_offscreen(640, 360)
    renderer = Renderer(target, skeleton)
    renderer.draw(pose, camera, game_view=None, hud_state=None)
    image = target.read_pixels()
"""

from imumocap.render.camera import Camera, CameraRig, OrbitCamera, first_person, third_person
from imumocap.render.context import (
    InputEvent,
    RenderTarget,
    WindowTarget,
    create_offscreen,
    create_window,
)
from imumocap.render.hud import HudState, SensorRow
from imumocap.render.params import RenderParams
from imumocap.render.scene import GameView, Piece, Renderer

__all__ = [
    "Camera",
    "CameraRig",
    "GameView",
    "HudState",
    "InputEvent",
    "OrbitCamera",
    "Piece",
    "RenderParams",
    "RenderTarget",
    "Renderer",
    "SensorRow",
    "WindowTarget",
    "create_offscreen",
    "create_window",
    "first_person",
    "third_person",
]
