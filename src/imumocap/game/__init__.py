"""imumocap.game."""
