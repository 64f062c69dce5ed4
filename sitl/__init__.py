"""sitl: a batched multirotor simulator that writes real ArduPilot logs and flies live over MAVLink.

The names below are the public API (``tests/sitl/test_exports.py`` checks this list): specs
(``sitl.spec``) and the simulator (``sitl.sim``), faults, the trace contract, log and label
writing, data-set generation and its presets. ``import sitl`` loads numpy only: pymavlink is
imported by ``sitl.fly`` itself, after it has chosen MAVLink 2.
"""

from sitl.dflog import LogRates, LogWriter, write_log
from sitl.faults import FaultSpec
from sitl.generate import GenerateOptions, generate
from sitl.labels import LabelError, make_label, read_label, severity_at, validate_label, write_label
from sitl.presets import PRESETS, preset_by_name
from sitl.sim import Simulator, simulate
from sitl.spec import FlightSpec
from sitl.trace import FlightTrace

__all__ = [
    "PRESETS",
    "FaultSpec",
    "FlightSpec",
    "FlightTrace",
    "GenerateOptions",
    "LabelError",
    "LogRates",
    "LogWriter",
    "Simulator",
    "generate",
    "make_label",
    "preset_by_name",
    "read_label",
    "severity_at",
    "simulate",
    "validate_label",
    "write_label",
    "write_log",
]
