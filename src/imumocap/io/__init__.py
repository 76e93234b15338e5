"""Recordings and file formats: the native recording format and the CSV stream format."""

from imumocap.io.csvstream import CsvRecorder, read_csv_stream, write_csv_stream
from imumocap.io.recording import (
    Recorder,
    Recording,
    RecordingWarning,
    is_recording,
    read_recording,
    write_recording,
)

__all__ = [
    "CsvRecorder",
    "Recorder",
    "Recording",
    "RecordingWarning",
    "is_recording",
    "read_csv_stream",
    "read_recording",
    "write_csv_stream",
    "write_recording",
]
