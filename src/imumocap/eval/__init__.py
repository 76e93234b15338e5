"""imumocap.eval."""
