"""imumocap.calibration: sensor readings to bone rotations (paper Eq. 1-8) and the pose wizard.

Pure: no threads, no I/O, no rendering. See ``docs/calibration.md`` for the maths in our frame.
"""

from imumocap.calibration.averaging import mean_rotation, window_mean
from imumocap.calibration.calibrate import (
    Calibration,
    CalibrationReport,
    attention_mismatch_rad,
    calibrate,
    calibration_report,
    heading_drift,
    recalibrate_heading,
)
from imumocap.calibration.params import CalibrationParams, SmoothingParams
from imumocap.calibration.remap import (
    AxisRemap,
    axis_remap_quat,
    remap_to_world,
    unity_from_world_point,
    unity_from_world_quat,
)
from imumocap.calibration.smoothing import OneEuroRotationFilter, RotationSmoother
from imumocap.calibration.wizard import Phase, Wizard, WizardState, schedule_from_events

__all__ = [
    "AxisRemap",
    "Calibration",
    "CalibrationParams",
    "CalibrationReport",
    "OneEuroRotationFilter",
    "Phase",
    "RotationSmoother",
    "SmoothingParams",
    "Wizard",
    "WizardState",
    "attention_mismatch_rad",
    "axis_remap_quat",
    "calibrate",
    "calibration_report",
    "heading_drift",
    "mean_rotation",
    "recalibrate_heading",
    "remap_to_world",
    "schedule_from_events",
    "unity_from_world_point",
    "unity_from_world_quat",
    "window_mean",
]
