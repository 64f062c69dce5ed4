"""fdi-monitor: rotor fault detection, isolation and severity for ArduPilot multirotors.

The onboard package: log and MAVLink readers, the one state pipeline, inference and the daemon.
It never imports ``training`` (no torch onboard) nor ``sitl`` (the daemon must not know whether its
vehicle is simulated).

The names below are the public API of the readers and the pipeline
(``tests/monitor/test_monitor_exports.py`` checks this list). ``import monitor`` stays light: numpy
only, no pymavlink, onnxruntime or prometheus-client (the daemon's modules import those
themselves).
"""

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
from monitor.logs.dataflash import DataFlashLog, DataFlashWriter
from monitor.logs.decode import MavClock, decode_log, decode_mavlink, iter_samples
from monitor.logs.logdata import LogData, Sample, Stream
from monitor.logs.readers import iter_log_samples, load_log, log_kind, read_bin
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import FRAMES, Frame, Motor, frame_by_name, frame_from_params
from monitor.pipeline.resample import FEATURES_BASE
from monitor.pipeline.timeline import (
    NO_RPM_WARNING,
    Segment,
    Timeline,
    build_timeline,
    feature_names,
)
from monitor.pipeline.window import (
    StreamingPipeline,
    Windows,
    log_windows,
    relative_windows,
    windows,
)

__all__ = [
    "FEATURES_BASE",
    "FRAMES",
    "NO_RPM_WARNING",
    "ConfigError",
    "DataFlashLog",
    "DataFlashWriter",
    "FdiError",
    "Frame",
    "FrameError",
    "LinkError",
    "LogData",
    "LogFormatError",
    "MavClock",
    "MissingDataError",
    "ModelError",
    "Motor",
    "PipelineConfig",
    "PipelineError",
    "Sample",
    "Segment",
    "Stream",
    "StreamingPipeline",
    "Timeline",
    "Windows",
    "build_timeline",
    "decode_log",
    "decode_mavlink",
    "feature_names",
    "frame_by_name",
    "frame_from_params",
    "iter_log_samples",
    "iter_samples",
    "load_log",
    "log_kind",
    "log_windows",
    "read_bin",
    "relative_windows",
    "windows",
]
