"""imumocap.io."""
