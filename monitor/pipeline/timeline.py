"""The state timeline: decoded log data -> fixed-rate in-flight states, the one feature code.

Features, in this order (``FEATURES_BASE`` then one channel per rotor, ArduPilot motor order):
position N, E, D (m); roll, pitch, yaw (rad); body velocities u, v, w (m/s, FRD); body rates
p, q, r (rad/s); ``rotor1 .. rotorN`` (ESC rpm, or motor output in microseconds).

The batch path (``build_timeline``) and the streaming path (``monitor.pipeline.window.StreamingPipeline``)
share the arithmetic of ``monitor.pipeline.resample``: ``clean_stream`` (NaN /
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
import numpy.typing as npt

from monitor.errors import MissingDataError, PipelineError
from monitor.logs.logdata import LogData, Stream
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import Frame, detect_frame, frame_configured, motor_function
from monitor.pipeline.params import ParamTimeline
from monitor.pipeline.resample import (
    FEATURES_BASE,
    GAP,
    OK,
    BoolArray,
    FloatArray,
    RotorChannel,
    StatePlan,
    assemble_states,
    clean_stream,
    find_brackets,
    grid_index_first,
    grid_index_last,
    grid_times,
    prepare_attitude,
)

__all__ = [
    "ARMED",
    "DEFAULT_PWM_MIN_US",
    "EVENT_STREAMS",
    "MotorEpoch",
    "NO_RPM_WARNING",
    "Segment",
    "Timeline",
    "armed_at_start",
    "build_timeline",
    "choose_rotor_channel",
    "feature_names",
    "heartbeat_type",
    "is_servo_function",
    "motor_epochs",
    "motor_outputs",
    "pwm_min_param",
    "rotor_sources",
    "servo_functions",
    "stream_arrays",
    "unmapped_motors",
]

logger = logging.getLogger(__name__)

NO_RPM_WARNING = "no ESC RPM: using motor outputs"
DEFAULT_PWM_MIN_US = 1000.0  # a motor output's zero of effort where MOT_PWM_MIN is unset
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


def pwm_min_param(params: Mapping[str, float], default: float = DEFAULT_PWM_MIN_US) -> float:
    """MOT_PWM_MIN where the vehicle sets it (> 0), else ``default``."""
    value = float(params.get("MOT_PWM_MIN", 0.0) or 0.0)
    return value if math.isfinite(value) and value > 0 else default


@dataclass(frozen=True)
class MotorEpoch:
    """A span of the log with one motor map: from ``t_start_s`` (``-inf`` for the first) to
    the next epoch's start. ``unmapped``: motors that SERVOn_FUNCTION puts on no output."""

    t_start_s: float
    sources: tuple[tuple[str, str], ...]  # (stream, field) per rotor, motor order
    unmapped: tuple[int, ...] = ()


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
    pwm_min_us: float = DEFAULT_PWM_MIN_US  # MOT_PWM_MIN: a motor output's zero of effort
    # the motor maps in time order (SERVOn_FUNCTION as it changes); () or one: rotor_sources
    motor_epochs: tuple[MotorEpoch, ...] = ()

    @property
    def flight_s(self) -> float:
        """In-flight time: the number of states times the grid period."""
        return sum(len(s) for s in self.segments) / self.rate_hz

    @property
    def n_states(self) -> int:
        return sum(len(s) for s in self.segments)


# --------------------------------------------------------------------------------------------
# Frame and rotor channel


_SERVO_FUNCTION = re.compile(r"SERVO(\d+)_FUNCTION")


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
        found = sorted(ch for ch, fn in functions.items() if fn == motor_function(motor))
        if found:
            channels.append(found[0])
        else:
            channels.append(motor)
            warnings.append(
                f"no SERVOn_FUNCTION = {motor_function(motor)} (motor {motor}): using output {motor} "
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
    return tuple(k for k in range(1, frame.rotor_count + 1) if motor_function(k) not in used)


def rotor_sources(
    frame: Frame, rotor_channel: RotorChannel, params: Mapping[str, float]
) -> tuple[tuple[tuple[str, str], ...], list[str]]:
    """(stream, field) of each rotor channel, in motor order, and the mapping's warnings.

    ESC telemetry instances and motor outputs are both numbered by output channel, so the same
    SERVOn_FUNCTION mapping selects ``escK`` or ``motors.cK``.
    """
    channels, warnings = motor_outputs(frame, params)
    return _sources(rotor_channel, channels), warnings


def is_servo_function(name: str) -> bool:
    return name.startswith("SERVO") and _SERVO_FUNCTION.fullmatch(name) is not None


def motor_epochs(
    frame: Frame, rotor_channel: RotorChannel, params: ParamTimeline
) -> tuple[tuple[MotorEpoch, ...], list[str]]:
    """The motor map of each span of the log (SERVOn_FUNCTION from the instant it is set), and a
    warning for each change. A change that keeps the map (sources and unmapped motors) is none."""
    epochs: list[MotorEpoch] = []
    warnings: list[str] = []
    for t_s, values in params.epochs(_SERVO_FUNCTION):
        channels, _ = motor_outputs(frame, values)
        epoch = MotorEpoch(t_s, _sources(rotor_channel, channels), unmapped_motors(frame, values))
        if epochs and (epoch.sources, epoch.unmapped) == (epochs[-1].sources, epochs[-1].unmapped):
            continue
        if epochs:
            what = f"motors 1..{frame.rotor_count} on outputs {','.join(map(str, channels))}"
            if epoch.unmapped:
                what = f"motor {', '.join(map(str, epoch.unmapped))} on no output channel"
            warnings.append(f"SERVOn_FUNCTION changes at {t_s:.1f} s: {what} from then on")
        epochs.append(epoch)
    return tuple(epochs), warnings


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
    log: LogData, frame: Frame, cfg: PipelineConfig, params: ParamTimeline | None = None
) -> tuple[RotorChannel, tuple[tuple[str, str], ...], list[str]]:
    """ESC rpm where every rotor has non-zero rpm; else motor outputs, with a warning. The motor
    map is the one at the log's start (``params``: the log's ``ParamTimeline``)."""
    start = (params or ParamTimeline.from_log(log)).initial
    channels, warnings = motor_outputs(frame, start)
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


def armed_at_start(log: LogData, params: ParamTimeline | None = None) -> tuple[bool, list[str]]:
    """Armed state before the first arming sample: the opposite of that sample; with none, the
    whole log is armed when LOG_DISARMED is 0 (ArduPilot then logs only while armed)."""
    stream = log.streams.get(ARMED)
    if stream is not None and len(stream) and "armed" in stream.values:
        first = stream.values["armed"][np.isfinite(stream.values["armed"])]
        if first.size:
            return not bool(first[0] > 0.5), []
    start = (params or ParamTimeline.from_log(log)).initial
    if float(start.get("LOG_DISARMED", 0.0)) == 0.0:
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
    params = ParamTimeline.from_log(log)
    start = params.initial
    frame = detect_frame(start, log.messages, heartbeat_type(log))
    if not frame_configured(start, log.messages):
        warnings.append(f"no frame parameters: frame {frame.name} from the HEARTBEAT type")
    channel, sources, channel_warnings = choose_rotor_channel(log, frame, cfg, params)
    epochs, epoch_warnings = motor_epochs(frame, channel, params)
    warnings += channel_warnings + epoch_warnings
    at_start, arm_warnings = armed_at_start(log, params)
    warnings += arm_warnings
    plan = StatePlan.make(channel, sources, cfg, at_start, [e.sources for e in epochs[1:]])
    dropped: dict[str, int] = {}
    t_grid, states, reason, bounds = _grid_states(log, plan, epochs, cfg, dropped)
    segments = [
        seg
        for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        for seg in _segments(t_grid[a:b], states[a:b], reason[a:b] == OK)
    ]
    warnings += _segment_warnings(segments, reason, cfg)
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
        pwm_min_us=pwm_min_param(start),
        motor_epochs=epochs,
    )
    for w in warnings:
        logger.info("%s", w)
    return timeline


def epoch_bounds(t_grid: FloatArray, epochs: Sequence[MotorEpoch]) -> list[int]:
    """Grid indices where each motor epoch starts (its first point at or after its start), with
    0 first and the grid's length last: epoch ``e`` holds rows ``bounds[e]:bounds[e + 1]``."""
    starts = np.array([e.t_start_s for e in epochs[1:]], dtype=np.float64)
    return [0, *np.searchsorted(t_grid, starts, side="left").tolist(), int(t_grid.shape[0])]


def _grid_states(
    log: LogData,
    plan: StatePlan,
    epochs: Sequence[MotorEpoch],
    cfg: PipelineConfig,
    dropped: dict[str, int],
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int8], list[int]]:
    """The reference grid over the EKF stream's span, the states on it (each motor epoch's rows
    through its own map), each row's reason (``OK`` in flight) and the epochs' bounds
    (``epoch_bounds``); samples dropped in cleaning are counted in ``dropped``."""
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
    if len(epochs) <= 1:
        states, reason = assemble_states(t_grid, find_brackets(t_grid, arrays, armed, plan), plan)
        return t_grid, states, reason, [0, int(t_grid.shape[0])]
    bounds = epoch_bounds(t_grid, epochs)
    parts = []
    for e, a, b in zip(epochs, bounds[:-1], bounds[1:], strict=True):
        if b == a:
            continue
        sub_plan, sub_grid = plan.with_sources(e.sources), t_grid[a:b]
        parts.append(
            assemble_states(sub_grid, find_brackets(sub_grid, arrays, armed, sub_plan), sub_plan)
        )
    states = np.concatenate([st for st, _ in parts])
    reason = np.concatenate([rs for _, rs in parts])
    return t_grid, states, reason, bounds


def _segment_warnings(
    segments: list[Segment], reason: npt.NDArray[np.int8], cfg: PipelineConfig
) -> list[str]:
    if not segments:
        return ["no in-flight part (armed with rotors turning) in this log"]
    if len(segments) == 1:
        return []
    ok = np.flatnonzero(reason == OK)
    inner = reason[ok[0] : ok[-1] + 1]
    gap_runs = int(np.sum(np.diff(np.concatenate(([0], (inner == GAP).astype(np.int8)))) == 1))
    if not gap_runs:
        return []
    return [
        f"{gap_runs} data gap(s) longer than {cfg.max_gap_s:g} s split the flight "
        f"into {len(segments)} segments"
    ]
