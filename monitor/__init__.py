"""fdi-monitor: rotor fault detection, isolation and severity for ArduPilot multirotors.

The onboard package: log and MAVLink readers, the one state pipeline, inference and the daemon.
It never imports ``training`` (no torch onboard) nor ``sitl`` (the daemon must not know whether its
vehicle is simulated).
"""

from __future__ import annotations

from monitor.errors import (
    ConfigError,
    FdiError,
    FrameError,
    LinkError,
    LogFormatError,
    MissingDataError,
    ModelError,
    PipelineError,
)
from monitor.frames import FRAMES, Frame, Motor, frame_by_name, frame_from_params
from monitor.logdata import LogData, Sample, Stream

__all__ = [
    "FRAMES",
    "ConfigError",
    "FdiError",
    "Frame",
    "FrameError",
    "LinkError",
    "LogData",
    "LogFormatError",
    "MissingDataError",
    "ModelError",
    "Motor",
    "PipelineError",
    "Sample",
    "Stream",
    "frame_by_name",
    "frame_from_params",
]
