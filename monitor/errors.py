"""The monitor's exceptions, one small tree::

    FdiError
    ├── ConfigError          fatal: a bad configuration value (names its key)
    ├── LogFormatError       a log that cannot be read at all (empty, not DataFlash, no FMT)
    ├── PipelineError        the log reads but cannot become a state timeline
    │   ├── FrameError       unknown or unsupported frame
    │   └── MissingDataError a required stream (EKF, attitude, rotors) is absent
    ├── LinkError            recoverable: the MAVLink connection failed or dropped
    └── ModelError           recoverable: model file missing, or its metadata does not fit the data

Command-line tools turn an ``FdiError`` into a one-line message and exit code 2.
"""

from __future__ import annotations


class FdiError(Exception):
    """Base of every error the monitor raises on purpose."""


class ConfigError(FdiError):
    """A configuration value is invalid. Fatal at start-up; the message names the key."""


class LogFormatError(FdiError):
    """The file is not a readable log."""


class PipelineError(FdiError):
    """The log was read but does not give a state timeline."""


class FrameError(PipelineError):
    """The vehicle's frame is unknown or unsupported."""


class MissingDataError(PipelineError):
    """A stream the timeline needs is absent."""


class LinkError(FdiError):
    """A MAVLink connection failed."""


class ModelError(FdiError):
    """A model cannot be loaded or does not match the data."""
