"""Recordings and file formats: the native recording format and the CSV stream format."""

from imumocap.io.recording import (
    Recorder,
    Recording,
    RecordingWarning,
    read_recording,
    write_recording,
)

__all__ = ["Recorder", "Recording", "RecordingWarning", "read_recording", "write_recording"]
