"""imumocap.render."""
