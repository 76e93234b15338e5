"""imumocap.calibration."""
