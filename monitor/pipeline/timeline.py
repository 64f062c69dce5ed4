"""The state timeline: decoded log data -> fixed-rate in-flight states, the one feature code.

Features, in this order (``FEATURES_BASE`` then one channel per rotor, ArduPilot motor order):
position N, E, D (m); roll, pitch, yaw (rad); body velocities u, v, w (m/s, FRD); body rates
p, q, r (rad/s); ``rotor1 .. rotorN`` (ESC rpm, or motor output in microseconds).

The batch path (``build_timeline``) and the streaming path (``monitor.pipeline.window.StreamingPipeline``)
share the arithmetic of ``monitor.pipeline.resample`` (re-exported here): ``clean_stream`` (NaN /
out-of-order samples dropped), ``unwrap_continue`` (angle unwrapping), ``grid_times`` (the
reference grid) and ``assemble_states`` (bracketing, gap test, linear interpolation, body-frame
rotation, in-flight test). Every grid row
depends only on the samples that bracket it, so both paths give the same states. See
``docs/pipeline.md`` for every choice.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from monitor.errors import FrameError, MissingDataError, PipelineError
from monitor.logs.logdata import LogData, Stream
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import (
    FRAMES,
    Frame,
    frame_from_heartbeat,
    frame_from_legacy,
    frame_from_params,
)
from monitor.pipeline.resample import (
    ATTITUDE_FIELDS,
    DISARMED,
    EKF_FIELDS,
    FEATURES_BASE,
    GAP,
    OK,
    POSITION_IDX,
    RATES_FIELDS,
    REASONS,
    STOPPED,
    YAW_IDX,
    BoolArray,
    Brackets,
    FloatArray,
    RotorChannel,
    StatePlan,
    armed_at,
    assemble_states,
    clean_stream,
    find_brackets,
    grid_index_first,
    grid_index_last,
    grid_times,
    ned_to_body,
    prepare_attitude,
    unwrap_continue,
    wrap_pi,
    wrap_pi_inplace,
)

__all__ = [
    "ARMED",
    "ATTITUDE_FIELDS",
    "DISARMED",
    "EKF_FIELDS",
    "EVENT_STREAMS",
    "FEATURES_BASE",
    "GAP",
    "NO_RPM_WARNING",
    "OK",
    "POSITION_IDX",
    "RATES_FIELDS",
    "REASONS",
    "STOPPED",
    "YAW_IDX",
    "BoolArray",
    "Brackets",
    "FloatArray",
    "PipelineConfig",
    "RotorChannel",
    "Segment",
    "StatePlan",
    "Timeline",
    "armed_at",
    "armed_at_start",
    "assemble_states",
    "build_timeline",
    "choose_rotor_channel",
    "clean_stream",
    "detect_frame",
    "feature_names",
    "find_brackets",
    "grid_index_first",
    "grid_index_last",
    "grid_times",
    "heartbeat_type",
    "motor_outputs",
    "ned_to_body",
    "prepare_attitude",
    "rotor_sources",
    "stream_arrays",
    "unwrap_continue",
    "wrap_pi",
    "wrap_pi_inplace",
]

logger = logging.getLogger(__name__)

NO_RPM_WARNING = "no ESC RPM: using motor outputs"
ARMED = "armed"
EVENT_STREAMS = frozenset({ARMED, "vehicle"})  # state changes, not sampled: no rate
GRID_PER_EKF_SAMPLE = 20  # more grid points per EKF sample than this: a corrupt timestamp


def feature_names(rotor_count: int) -> tuple[str, ...]:
    return FEATURES_BASE + tuple(f"rotor{i}" for i in range(1, rotor_count + 1))


@dataclass
class Segment:
    """A run of consecutive in-flight states on the grid, without gaps."""

    t_s: FloatArray  # (n,) log time of each state
    states: FloatArray  # (n, F)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def pwm_min_param(params: Mapping[str, float], default: float = 1000.0) -> float:
    """MOT_PWM_MIN where the vehicle sets it (> 0), else ``default``."""
    value = float(params.get("MOT_PWM_MIN", 0.0) or 0.0)
    return value if math.isfinite(value) and value > 0 else default


@dataclass
class Timeline:
    frame: Frame
    rotor_count: int
    rotor_channel: RotorChannel
    feature_names: tuple[str, ...]
    segments: list[Segment]
    warnings: list[str]
    rate_hz: float
    rotor_sources: tuple[tuple[str, str], ...]  # (stream, field) per rotor, motor order
    armed_at_start: bool  # armed state before the first arming event (see docs/pipeline.md)
    firmware: str = ""
    stream_rates_hz: dict[str, float] = field(default_factory=dict)  # canonical stream -> Hz
    dropped: dict[str, int] = field(default_factory=dict)  # reason -> samples dropped
    grid_points: int = 0  # points of the reference grid (in flight or not)
    pwm_min_us: float = (
        1000.0  # MOT_PWM_MIN: a motor output's zero of effort (monitor.model.calibrate)
    )

    @property
    def flight_s(self) -> float:
        """In-flight time: the number of states times the grid period."""
        return sum(len(s) for s in self.segments) / self.rate_hz

    @property
    def n_states(self) -> int:
        return sum(len(s) for s in self.segments)


# --------------------------------------------------------------------------------------------
# Frame and rotor channel


_FRAME_NAMES = {  # "Frame: HEXA/CW_X" as ArduCopter prints it -> monitor.pipeline.frames name
    "QUAD/X": "quad-x",
    "QUAD/CW_X": "quad-cw-x",
    "HEXA/PLUS": "hexa-plus",
    "HEXA/X": "hexa-x",
    "HEXA/H": "hexa-h",
    "HEXA/DJI_X": "hexa-dji-x",
    "HEXA/CW_X": "hexa-cw-x",
}
_CLASS_ROTORS = {"QUAD": 4, "HEXA": 6, "OCTA": 8, "OCTAQUAD": 8, "Y6": 6, "TRI": 3}
_FRAME_MSG = re.compile(r"^Frame:\s*([A-Z0-9_]+)(?:/([A-Z0-9_]+))?")
_SERVO_FUNCTION = re.compile(r"SERVO(\d+)_FUNCTION")


def _frame_message(messages: Sequence[tuple[float, str]]) -> tuple[str, str] | None:
    for _, text in messages:
        m = _FRAME_MSG.match(text.strip())
        if m:
            return m.group(1), m.group(2) or ""
    return None


def detect_frame(
    params: Mapping[str, float],
    messages: Sequence[tuple[float, str]],
    mav_type: int | None = None,
) -> Frame:
    """The frame from FRAME_CLASS / FRAME_TYPE; old logs: FRAME and the "Frame:" message; a
    telemetry log without parameters: the HEARTBEAT type (X layout assumed)."""
    if "FRAME_CLASS" in params:
        cls = _frame_param(params, "FRAME_CLASS", 0)
        typ = _frame_param(params, "FRAME_TYPE", 1)
        if cls == 0:
            raise FrameError("FRAME_CLASS=0 (undefined): the vehicle's frame is not configured")
        return frame_from_params(cls, typ)
    msg = _frame_message(messages)
    if "FRAME" in params:
        rotors = _CLASS_ROTORS.get(msg[0], 0) if msg else 4  # 3.4 builds: one binary per class
        if msg and not rotors:
            raise FrameError(f"unsupported legacy frame class {msg[0]!r}")
        return frame_from_legacy(_frame_param(params, "FRAME", 0), rotors)
    if msg and f"{msg[0]}/{msg[1]}" in _FRAME_NAMES:
        return FRAMES[_FRAME_NAMES[f"{msg[0]}/{msg[1]}"]]
    if mav_type is not None:
        return frame_from_heartbeat(mav_type)
    raise FrameError("no FRAME_CLASS / FRAME_TYPE (or FRAME) parameter and no 'Frame:' message")


def _frame_param(params: Mapping[str, float], name: str, default: int) -> int:
    """A frame parameter as an integer; ``FrameError`` for a value no autopilot writes."""
    value = float(params.get(name, default))
    if not math.isfinite(value) or not 0 <= value < 256:
        raise FrameError(f"{name} = {value!r}: not a frame parameter value (a corrupt log?)")
    return int(value)


def heartbeat_type(log: LogData) -> int | None:
    """MAV_TYPE of the vehicle's HEARTBEAT (the ``vehicle`` stream of a telemetry log)."""
    stream = log.streams.get("vehicle")
    if stream is None or "mav_type" not in stream.values or len(stream) == 0:
        return None
    types = stream.values["mav_type"][np.isfinite(stream.values["mav_type"])]
    return int(types[-1]) if types.size else None


def servo_functions(params: Mapping[str, float]) -> dict[int, int]:
    """Output channel (1-based) -> SERVOn_FUNCTION value, from the log's or vehicle's parameters."""
    functions: dict[int, int] = {}
    for name, value in params.items():
        m = _SERVO_FUNCTION.fullmatch(name) if name.startswith("SERVO") else None
        if m and math.isfinite(value) and abs(value) < 2**31:  # a corrupt value: no function
            functions[int(m.group(1))] = int(value)
    return functions


def motor_outputs(frame: Frame, params: Mapping[str, float]) -> tuple[tuple[int, ...], list[str]]:
    """Output channel (1-based) of each motor, through SERVOn_FUNCTION (33 = motor 1, ...)."""
    functions = servo_functions(params)
    n = frame.rotor_count
    if not functions:
        return tuple(range(1, n + 1)), [
            f"no SERVOn_FUNCTION parameters: motors 1..{n} on outputs 1..{n}"
        ]
    warnings: list[str] = []
    channels: list[int] = []
    for motor in range(1, n + 1):
        found = sorted(ch for ch, fn in functions.items() if fn == 32 + motor)
        if found:
            channels.append(found[0])
        else:
            channels.append(motor)
            warnings.append(
                f"no SERVOn_FUNCTION = {32 + motor} (motor {motor}): using output {motor} "
                f"(SERVO{motor}_FUNCTION = {functions.get(motor, 0)})"
            )
    return tuple(channels), warnings


def unmapped_motors(frame: Frame, params: Mapping[str, float]) -> tuple[int, ...]:
    """Motors that the log's SERVOn_FUNCTION parameters put on no output channel.

    An output switched away from its motor function (passthrough, say, as when a script takes a
    motor from the autopilot) no longer carries the mixer's command, and the autopilot no longer
    controls that rotor: the closed loop a model learned is broken, so such a vehicle is outside
    any model's domain. Empty when the parameters are absent (outputs 1..N are then assumed).
    """
    functions = servo_functions(params)
    if not functions:
        return ()
    used = set(functions.values())
    return tuple(k for k in range(1, frame.rotor_count + 1) if 32 + k not in used)


def rotor_sources(
    frame: Frame, rotor_channel: RotorChannel, params: Mapping[str, float]
) -> tuple[tuple[tuple[str, str], ...], list[str]]:
    """(stream, field) of each rotor channel, in motor order, and the mapping's warnings.

    ESC telemetry instances and motor outputs are both numbered by output channel, so the same
    SERVOn_FUNCTION mapping selects ``escK`` or ``motors.cK``.
    """
    channels, warnings = motor_outputs(frame, params)
    return _sources(rotor_channel, channels), warnings


def _sources(rotor_channel: RotorChannel, channels: tuple[int, ...]) -> tuple[tuple[str, str], ...]:
    if rotor_channel == "rpm":
        return tuple((f"esc{ch}", "rpm") for ch in channels)
    return tuple(("motors", f"c{ch}") for ch in channels)


def _has_rpm(stream: Stream | None) -> bool:
    if stream is None or "rpm" not in stream.values or len(stream) == 0:
        return False
    rpm = stream.values["rpm"]
    return bool(np.any(np.isfinite(rpm) & (rpm != 0)))


def choose_rotor_channel(
    log: LogData, frame: Frame, cfg: PipelineConfig
) -> tuple[RotorChannel, tuple[tuple[str, str], ...], list[str]]:
    """ESC rpm where every rotor has non-zero rpm; else motor outputs, with a warning."""
    channels, warnings = motor_outputs(frame, log.params)
    rpm_sources, pwm_sources = _sources("rpm", channels), _sources("pwm", channels)
    escs = [log.streams.get(s) for s, _ in rpm_sources]
    missing = [s for (s, _), st in zip(rpm_sources, escs, strict=True) if st is None]
    silent = [s for (s, _), st in zip(rpm_sources, escs, strict=True) if st and not _has_rpm(st)]
    if cfg.rotor_channel == "rpm" or (cfg.rotor_channel == "auto" and not missing and not silent):
        if missing or silent:
            raise MissingDataError(
                f"rotor_channel 'rpm' asked for, but ESC rpm is missing for {missing or silent}"
            )
        return "rpm", rpm_sources, warnings
    if "motors" not in log.streams:
        raise MissingDataError("no rotor data: neither ESC rpm nor motor outputs (RCOU)")
    if cfg.rotor_channel == "auto":
        if len(missing) == len(rpm_sources):
            why = "no ESC telemetry"
        elif missing:
            why = f"ESC instance missing for {', '.join(missing)}"
        else:
            why = f"ESC rpm is 0 throughout for {', '.join(silent)}"
        warnings.append(f"{NO_RPM_WARNING} ({why})")
    return "pwm", pwm_sources, warnings


def armed_at_start(log: LogData) -> tuple[bool, list[str]]:
    """Armed state before the first arming sample: the opposite of that sample; with none, the
    whole log is armed when LOG_DISARMED is 0 (ArduPilot then logs only while armed)."""
    stream = log.streams.get(ARMED)
    if stream is not None and len(stream) and "armed" in stream.values:
        first = stream.values["armed"][np.isfinite(stream.values["armed"])]
        if first.size:
            return not bool(first[0] > 0.5), []
    if float(log.params.get("LOG_DISARMED", 0.0)) == 0.0:
        return True, ["no arming events: LOG_DISARMED=0, so the whole log is taken as armed"]
    return False, ["no arming events and LOG_DISARMED=1: the vehicle is taken as never armed"]


# --------------------------------------------------------------------------------------------
# Batch path


def stream_arrays(
    log: LogData, name: str, fields: tuple[str, ...], dropped: dict[str, int] | None = None
) -> tuple[FloatArray, FloatArray]:
    """Cleaned ``(t, values)`` of one canonical stream with the given field columns."""
    stream = log.streams.get(name)
    if stream is None or len(stream) == 0:
        return np.zeros(0), np.zeros((0, len(fields)))
    missing = [f for f in fields if f not in stream.values]
    if missing:
        raise MissingDataError(f"stream {name!r} has no field(s) {', '.join(missing)}")
    t = np.asarray(stream.t_s, dtype=np.float64)
    values = np.stack([np.asarray(stream.values[f], dtype=np.float64) for f in fields], axis=1)
    t, values = clean_stream(t, values, dropped)
    if name == "attitude":
        values = prepare_attitude(values)
    return t, values


_STREAM_HELP = {
    "ekf": "no EKF position/velocity (XKF1, NKF1 or LOCAL_POSITION_NED)",
    "attitude": "no attitude (ATT or ATTITUDE)",
    "rates": "no body rates (RATE or ATTITUDE)",
}


def _rate_hz(t: FloatArray) -> float:
    if t.shape[0] < 2 or t[-1] <= t[0]:
        return 0.0
    return float((t.shape[0] - 1) / (t[-1] - t[0]))


def _segments(t_grid: FloatArray, states: FloatArray, ok: BoolArray) -> list[Segment]:
    edges = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [
        Segment(t_grid[a:b].copy(), states[a:b].copy()) for a, b in zip(starts, stops, strict=True)
    ]


def build_timeline(log: LogData, cfg: PipelineConfig | None = None) -> Timeline:
    """Decoded log -> in-flight states on the reference grid, split into segments at gaps."""
    cfg = cfg or PipelineConfig()
    warnings = list(log.warnings)
    if log.truncated and not any("truncat" in w for w in warnings):
        warnings.append("log is truncated: using the records before the cut")
    frame = detect_frame(log.params, log.messages, heartbeat_type(log))
    if not any(k in log.params for k in ("FRAME_CLASS", "FRAME")) and not _frame_message(
        log.messages
    ):
        warnings.append(f"no frame parameters: frame {frame.name} from the HEARTBEAT type")
    channel, sources, channel_warnings = choose_rotor_channel(log, frame, cfg)
    warnings += channel_warnings
    at_start, arm_warnings = armed_at_start(log)
    warnings += arm_warnings
    plan = StatePlan.make(channel, sources, cfg, at_start)

    dropped: dict[str, int] = {}
    arrays = {name: stream_arrays(log, name, f, dropped) for name, f in plan.fields.items()}
    for name, (t, _) in arrays.items():
        if t.shape[0] == 0:
            raise MissingDataError(_STREAM_HELP.get(name, f"no usable samples in stream {name!r}"))
    armed = stream_arrays(log, ARMED, ("armed",), dropped)

    t_ekf = arrays["ekf"][0]
    k_first = grid_index_first(float(t_ekf[0]), cfg.rate_hz)
    k_stop = grid_index_last(float(t_ekf[-1]), cfg.rate_hz) + 1
    if k_stop - k_first > GRID_PER_EKF_SAMPLE * t_ekf.shape[0] + 1000:  # memory and time bound
        raise PipelineError(
            f"log time spans {float(t_ekf[-1] - t_ekf[0]):.0f} s for {t_ekf.shape[0]} EKF "
            f"samples: a corrupt timestamp (grid of {k_stop - k_first} points refused)"
        )
    t_grid = grid_times(k_first, k_stop, cfg.rate_hz)
    if t_grid.shape[0] == 0:
        raise MissingDataError("the EKF samples span no point of the reference grid")
    states, reason = assemble_states(t_grid, find_brackets(t_grid, arrays, armed, plan), plan)
    ok = reason == OK
    segments = _segments(t_grid, states, ok)

    if not segments:
        warnings.append("no in-flight part (armed with rotors turning) in this log")
    elif len(segments) > 1:
        inner = reason[np.flatnonzero(ok)[0] : np.flatnonzero(ok)[-1] + 1]
        gap_runs = int(np.sum(np.diff(np.concatenate(([0], (inner == GAP).astype(np.int8)))) == 1))
        if gap_runs:
            warnings.append(
                f"{gap_runs} data gap(s) longer than {cfg.max_gap_s:g} s split the flight "
                f"into {len(segments)} segments"
            )
    if any(dropped.values()):
        detail = ", ".join(f"{k} {v}" for k, v in sorted(dropped.items()) if v)
        warnings.append(f"dropped samples: {detail}")
    rates = {
        name: _rate_hz(s.t_s)
        for name, s in sorted(log.streams.items())
        if name not in EVENT_STREAMS
    }
    timeline = Timeline(
        frame=frame,
        rotor_count=frame.rotor_count,
        rotor_channel=channel,
        feature_names=feature_names(frame.rotor_count),
        segments=segments,
        warnings=warnings,
        rate_hz=cfg.rate_hz,
        rotor_sources=sources,
        armed_at_start=at_start,
        firmware=log.firmware,
        stream_rates_hz=rates,
        dropped=dropped,
        grid_points=int(t_grid.shape[0]),
        pwm_min_us=pwm_min_param(log.params),
    )
    for w in warnings:
        logger.info("%s", w)
    return timeline
