"""Decoded log data: what the readers produce and the timeline consumes (the readers' contract).

Every reader (DataFlash ``.bin``, ``.tlog``, live MAVLink) turns its messages, through the one decode
table in ``monitor.logs.decode``, into *canonical streams* in SI units. Canonical stream names and fields:

=============  ==============================================  ===========================
stream         fields (units)                                  sources
=============  ==============================================  ===========================
``attitude``   roll, pitch, yaw (rad)                          ATT; ATTITUDE
``rates``      p, q, r (rad/s)                                 RATE R/P/Y; ATTITUDE *speed
``ekf``        pn, pe, pd (m); vn, ve, vd (m/s)                XKF1 primary core; NKF1;
                                                               LOCAL_POSITION_NED
``escN``       rpm (rev/min) for motor N (1-based)             ESC Instance N-1;
                                                               ESC_TELEMETRY_1_TO_4/5_TO_8
``motors``     c1 .. c16 (microseconds), output channels       RCOU; SERVO_OUTPUT_RAW
``armed``      armed (0/1)                                     EV 10/11, ARM; HEARTBEAT
=============  ==============================================  ===========================

Time ``t_s`` is log time: seconds from the first timestamped record of the log (DataFlash
TimeUS, MAVLink time_boot_ms / time_usec), so labels (``onset_s``) and replay outputs agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass
class Stream:
    """One canonical stream: samples in time order."""

    name: str
    t_s: FloatArray  # (n,)
    values: dict[str, FloatArray]  # field -> (n,), SI units

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Sample:
    """One decoded sample of one canonical stream (the streaming path's unit)."""

    stream: str
    t_s: float
    values: dict[str, float]


@dataclass
class LogData:
    """Everything the timeline needs from one log, decoded and in SI units."""

    streams: dict[str, Stream]
    params: dict[str, float] = field(default_factory=dict)  # each parameter's last value
    # every parameter record in log order, (t_s, name, value): when each value was set
    # (monitor.pipeline.params.ParamTimeline); empty when the source gives no times
    param_records: list[tuple[float, str, float]] = field(default_factory=list)
    messages: list[tuple[float, str]] = field(
        default_factory=list
    )  # (t_s, text) from MSG/STATUSTEXT
    firmware: str = ""  # e.g. "ArduCopter V4.2.0-dev (abcdef)"; "" when unknown
    message_counts: dict[str, int] = field(default_factory=dict)  # raw message type -> count
    message_rates_hz: dict[str, float] = field(default_factory=dict)  # raw message type -> Hz
    warnings: list[str] = field(default_factory=list)
    skipped: int = 0  # corrupt or undecodable records, counted and logged, never fatal
    truncated: bool = False
