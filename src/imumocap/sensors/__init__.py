"""imumocap.sensors."""
