"""imumocap.skeleton."""
