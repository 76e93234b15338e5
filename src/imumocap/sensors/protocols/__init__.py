"""imumocap.sensors.protocols."""
