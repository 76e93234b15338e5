"""imumocap.motion."""
