"""Evaluation tools: MCAP flight recordings (Foxglove schemas) and trial videos."""

from vertinav.eval.recording import FlightRecording, RecordingError, read_recording, write_recording

__all__ = ["FlightRecording", "RecordingError", "read_recording", "write_recording"]
