"""HUD placeholder (replaced below)."""


class HudRenderer:
    def __init__(self, ctx, font_px=16):
        pass

    def draw(self, state, size):
        return 0

    def release(self):
        pass
