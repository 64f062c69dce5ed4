"""The state timeline: decoded log data -> fixed-rate in-flight states, the one feature code.

Features, in this order (``FEATURES_BASE`` then one channel per rotor, ArduPilot motor order):
position N, E, D (m); roll, pitch, yaw (rad); body velocities u, v, w (m/s, FRD); body rates
p, q, r (rad/s); ``rotor1 .. rotorN`` (ESC rpm, or motor output in microseconds).

The batch path (``build_timeline``) and the streaming path (``monitor.window.StreamingPipeline``)
share everything below the public API: ``clean_stream`` (NaN / out-of-order samples dropped),
``unwrap_continue`` (angle unwrapping), ``grid_times`` (the reference grid) and ``assemble_states``
(bracketing, gap test, linear interpolation, body-frame rotation, in-flight test). Every grid row
depends only on the samples that bracket it, so both paths give the same states. See
``docs/pipeline.md`` for every choice.
"""

from __future__ import annotations

import logging
import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import numpy.typing as npt

from monitor.errors import ConfigError, FrameError, MissingDataError
from monitor.frames import (
    FRAMES,
    Frame,
    frame_from_heartbeat,
    frame_from_legacy,
    frame_from_params,
)
from monitor.logdata import LogData, Stream

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
RotorChannel = Literal["rpm", "pwm"]

FEATURES_BASE = ("pn", "pe", "pd", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r")
POSITION_IDX = (0, 1, 2)
YAW_IDX = 5
NO_RPM_WARNING = "no ESC RPM: using motor outputs"

# Streams and fields the state needs (besides the rotor streams, which depend on the channel kind).
ATTITUDE_FIELDS = ("roll", "pitch", "yaw")
RATES_FIELDS = ("p", "q", "r")
EKF_FIELDS = ("pn", "pe", "pd", "vn", "ve", "vd")
ARMED = "armed"
EVENT_STREAMS = frozenset({ARMED, "vehicle"})  # state changes, not sampled: no rate

# Why a grid point is not a state (codes in ``assemble_states``' reason array).
OK, GAP, DISARMED, STOPPED = 0, 1, 2, 3
REASONS = {OK: "ok", GAP: "gap", DISARMED: "disarmed", STOPPED: "rotors stopped"}

_TWO_PI = 2.0 * math.pi


def feature_names(rotor_count: int) -> tuple[str, ...]:
    return FEATURES_BASE + tuple(f"rotor{i}" for i in range(1, rotor_count + 1))


@dataclass(frozen=True)
class PipelineConfig:
    """How logs become states and windows. Checked on construction; errors name the field."""

    rate_hz: float = 10.0  # reference grid rate
    window: int = 100  # states per window
    stride: int = 1  # states between consecutive batch windows
    max_gap_s: float = 1.0  # a longer gap in any required stream splits the timeline
    spin_pwm_us: float = 1250.0  # mean motor output above this: rotors turning (in flight)
    spin_rpm: float = 2000.0  # mean ESC rpm above this: rotors turning (in flight)
    rotor_channel: Literal["auto", "rpm", "pwm"] = "auto"  # auto: rpm where present, else pwm

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ConfigError:
            return ConfigError(f"pipeline.{name}: {why} (got {getattr(self, name)!r})")

        for name in ("rate_hz", "max_gap_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise bad(name, "must be a number")
            if not math.isfinite(value) or value <= 0:
                raise bad(name, "must be a finite number > 0")
            object.__setattr__(self, name, float(value))  # plain floats (numpy scalars too)
        for name in ("spin_pwm_us", "spin_rpm"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise bad(name, "must be a number")
            if not math.isfinite(value) or value < 0:
                raise bad(name, "must be a finite number >= 0")
            object.__setattr__(self, name, float(value))
        for name, low in (("window", 2), ("stride", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise bad(name, "must be an integer")
            if value < low:
                raise bad(name, f"must be >= {low}")
            object.__setattr__(self, name, int(value))
        if self.rotor_channel not in ("auto", "rpm", "pwm"):
            raise bad("rotor_channel", "must be 'auto', 'rpm' or 'pwm'")


@dataclass
class Segment:
    """A run of consecutive in-flight states on the grid, without gaps."""

    t_s: FloatArray  # (n,) log time of each state
    states: FloatArray  # (n, F)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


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

    @property
    def flight_s(self) -> float:
        """In-flight time: the number of states times the grid period."""
        return sum(len(s) for s in self.segments) / self.rate_hz

    @property
    def n_states(self) -> int:
        return sum(len(s) for s in self.segments)


# --------------------------------------------------------------------------------------------
# Frame and rotor channel


_FRAME_NAMES = {  # "Frame: HEXA/CW_X" as ArduCopter prints it -> monitor.frames name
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
        cls = int(params["FRAME_CLASS"])
        typ = int(params.get("FRAME_TYPE", 1))
        if cls == 0:
            raise FrameError("FRAME_CLASS=0 (undefined): the vehicle's frame is not configured")
        return frame_from_params(cls, typ)
    msg = _frame_message(messages)
    if "FRAME" in params:
        rotors = _CLASS_ROTORS.get(msg[0], 0) if msg else 4  # 3.4 builds: one binary per class
        if msg and not rotors:
            raise FrameError(f"unsupported legacy frame class {msg[0]!r}")
        return frame_from_legacy(int(params["FRAME"]), rotors)
    if msg and f"{msg[0]}/{msg[1]}" in _FRAME_NAMES:
        return FRAMES[_FRAME_NAMES[f"{msg[0]}/{msg[1]}"]]
    if mav_type is not None:
        return frame_from_heartbeat(mav_type)
    raise FrameError("no FRAME_CLASS / FRAME_TYPE (or FRAME) parameter and no 'Frame:' message")


def heartbeat_type(log: LogData) -> int | None:
    """MAV_TYPE of the vehicle's HEARTBEAT (the ``vehicle`` stream of a telemetry log)."""
    stream = log.streams.get("vehicle")
    if stream is None or "mav_type" not in stream.values or len(stream) == 0:
        return None
    types = stream.values["mav_type"][np.isfinite(stream.values["mav_type"])]
    return int(types[-1]) if types.size else None


def motor_outputs(frame: Frame, params: Mapping[str, float]) -> tuple[tuple[int, ...], list[str]]:
    """Output channel (1-based) of each motor, through SERVOn_FUNCTION (33 = motor 1, ...)."""
    functions = {}
    for name, value in params.items():
        m = re.fullmatch(r"SERVO(\d+)_FUNCTION", name)
        if m:
            functions[int(m.group(1))] = int(value)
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


def rotor_sources(
    frame: Frame, rotor_channel: RotorChannel, params: Mapping[str, float]
) -> tuple[tuple[tuple[str, str], ...], list[str]]:
    """(stream, field) of each rotor channel, in motor order, and the mapping's warnings.

    ESC telemetry instances and motor outputs are both numbered by output channel, so the same
    SERVOn_FUNCTION mapping selects ``escK`` or ``motors.cK``.
    """
    channels, warnings = motor_outputs(frame, params)
    if rotor_channel == "rpm":
        return tuple((f"esc{ch}", "rpm") for ch in channels), warnings
    return tuple(("motors", f"c{ch}") for ch in channels), warnings


def _has_rpm(stream: Stream | None) -> bool:
    if stream is None or "rpm" not in stream.values or len(stream) == 0:
        return False
    rpm = stream.values["rpm"]
    return bool(np.any(np.isfinite(rpm) & (rpm != 0)))


def choose_rotor_channel(
    log: LogData, frame: Frame, cfg: PipelineConfig
) -> tuple[RotorChannel, tuple[tuple[str, str], ...], list[str]]:
    """ESC rpm where every rotor has non-zero rpm; else motor outputs, with a warning."""
    rpm_sources, warnings = rotor_sources(frame, "rpm", log.params)
    pwm_sources, _ = rotor_sources(frame, "pwm", log.params)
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
# Shared maths (batch and streaming)


def wrap_pi(x: FloatArray) -> FloatArray:
    """Angles to [-pi, pi)."""
    return np.asarray(np.remainder(x + math.pi, _TWO_PI) - math.pi, dtype=np.float64)


def unwrap_continue(raw: FloatArray, prev_raw: float | None, prev_unwrapped: float) -> FloatArray:
    """Unwrap ``raw`` angles, continuing from the previous sample (None: start at raw[0]).

    Sequential cumulative sums, so unwrapping sample by sample gives the same floats as
    unwrapping the whole array at once.
    """
    if raw.size == 0:
        return raw.astype(np.float64)
    if prev_raw is not None and raw.shape[0] == 1:  # the streaming case, same sum as below
        return np.asarray(prev_unwrapped + wrap_pi(raw - prev_raw), dtype=np.float64)
    if prev_raw is None:
        steps = np.concatenate(([raw[0]], wrap_pi(np.diff(raw))))
    else:
        steps = np.concatenate(
            ([prev_unwrapped], wrap_pi(np.diff(np.concatenate(([prev_raw], raw)))))
        )
    out = np.cumsum(steps)
    return np.asarray(out if prev_raw is None else out[1:], dtype=np.float64)


def clean_stream(
    t_s: FloatArray, values: FloatArray, dropped: dict[str, int] | None = None
) -> tuple[FloatArray, FloatArray]:
    """Drop samples with a non-finite field, then samples not later than every earlier one."""
    finite = np.isfinite(t_s) & np.all(np.isfinite(values), axis=1)
    t_s, values = t_s[finite], values[finite]
    if t_s.size:
        prev_max = np.maximum.accumulate(np.concatenate(([-np.inf], t_s[:-1])))
        keep = t_s > prev_max
        if dropped is not None:
            dropped["nan"] = dropped.get("nan", 0) + int((~finite).sum())
            dropped["duplicate"] = dropped.get("duplicate", 0) + int((t_s == prev_max).sum())
            dropped["out_of_order"] = dropped.get("out_of_order", 0) + int((t_s < prev_max).sum())
        t_s, values = t_s[keep], values[keep]
    elif dropped is not None:
        dropped["nan"] = dropped.get("nan", 0) + int((~finite).sum())
    return t_s, values


def grid_index_first(t_s: float, rate_hz: float) -> int:
    return math.ceil(t_s * rate_hz)


def grid_index_last(t_s: float, rate_hz: float) -> int:
    return math.floor(t_s * rate_hz)


def grid_times(k_first: int, k_stop: int, rate_hz: float) -> FloatArray:
    """Grid times k / rate_hz for k in [k_first, k_stop)."""
    return np.arange(k_first, k_stop, dtype=np.float64) / rate_hz


@dataclass(frozen=True)
class StatePlan:
    """What the state needs from the streams: fields per stream and where each feature comes from.

    The value columns are the required streams' fields in ``fields`` order: attitude (roll, pitch,
    yaw: columns 0-2), rates (3-5), ekf (6-11), then the rotor streams.
    """

    rotor_channel: RotorChannel
    rotor_sources: tuple[tuple[str, str], ...]
    fields: dict[str, tuple[str, ...]]  # required stream -> fields (the column order)
    armed_at_start: bool
    max_gap_s: float
    spin_threshold: float

    @classmethod
    def make(
        cls,
        rotor_channel: RotorChannel,
        sources: tuple[tuple[str, str], ...],
        cfg: PipelineConfig,
        armed_at_start: bool,
    ) -> StatePlan:
        fields: dict[str, tuple[str, ...]] = {
            "attitude": ATTITUDE_FIELDS,
            "rates": RATES_FIELDS,
            "ekf": EKF_FIELDS,
        }
        for stream, name in sources:
            if name not in fields.get(stream, ()):
                fields[stream] = fields.get(stream, ()) + (name,)
        spin = cfg.spin_rpm if rotor_channel == "rpm" else cfg.spin_pwm_us
        return cls(rotor_channel, sources, fields, armed_at_start, cfg.max_gap_s, spin)

    @property
    def rotor_count(self) -> int:
        return len(self.rotor_sources)

    @cached_property
    def widths(self) -> tuple[int, ...]:
        return tuple(len(f) for f in self.fields.values())

    @cached_property
    def rotor_columns(self) -> list[int]:
        offsets, col = {}, 0
        for name, f in self.fields.items():
            offsets[name] = col
            col += len(f)
        return [offsets[s] + self.fields[s].index(f) for s, f in self.rotor_sources]


def prepare_attitude(values: FloatArray) -> FloatArray:
    """Attitude columns roll, pitch, yaw with roll and yaw unwrapped (whole stream at once)."""
    out = values.copy()
    out[:, 0] = unwrap_continue(values[:, 0], None, 0.0)
    out[:, 2] = unwrap_continue(values[:, 2], None, 0.0)
    return out


@dataclass
class Brackets:
    """The samples around each of g grid points, for the plan's S streams (C value columns).

    Where a sample is absent (``has_a`` / ``has_b`` false) its time and values are placeholders
    that ``assemble_states`` never uses.
    """

    t_a: FloatArray  # (g, S) time of the last sample before the point
    t_b: FloatArray  # (g, S) time of the first sample at or after the point
    has_a: BoolArray  # (g, S)
    has_b: BoolArray  # (g, S)
    v_a: FloatArray  # (g, C)
    v_b: FloatArray  # (g, C)
    armed: BoolArray  # (g,) armed at the point


def armed_at(t_grid: FloatArray, t_arm: FloatArray, v_arm: FloatArray, at_start: bool) -> BoolArray:
    """The arming step function: the last arming sample at or before each point."""
    if t_arm.shape[0] == 0:
        return np.full(t_grid.shape[0], at_start)
    idx = np.searchsorted(t_arm, t_grid, side="right") - 1
    return np.asarray(np.where(idx >= 0, v_arm[np.maximum(idx, 0), 0] > 0.5, at_start))


def find_brackets(
    t_grid: FloatArray,
    streams: Mapping[str, tuple[FloatArray, FloatArray]],
    armed: tuple[FloatArray, FloatArray],
    plan: StatePlan,
) -> Brackets:
    """Brackets of every grid point in whole cleaned streams (the batch path's lookup)."""
    g = t_grid.shape[0]
    t_a, t_b, has_a, has_b, v_a, v_b = [], [], [], [], [], []
    for name, fields in plan.fields.items():
        t_src, v_src = streams[name]
        n = t_src.shape[0]
        if n == 0:
            t_src, v_src = np.zeros(1), np.zeros((1, len(fields)))
        right = np.searchsorted(t_src, t_grid, side="left")  # first sample at or after
        rc = np.minimum(right, max(n - 1, 0))
        lc = np.maximum(right - 1, 0)
        t_a.append(t_src[lc])
        t_b.append(t_src[rc])
        has_a.append((right >= 1) & (n > 0))
        has_b.append(right < n)
        v_a.append(v_src[lc])
        v_b.append(v_src[rc])
    return Brackets(
        np.stack(t_a, axis=1).reshape(g, -1),
        np.stack(t_b, axis=1).reshape(g, -1),
        np.stack(has_a, axis=1).reshape(g, -1),
        np.stack(has_b, axis=1).reshape(g, -1),
        np.concatenate(v_a, axis=1),
        np.concatenate(v_b, axis=1),
        armed_at(t_grid, armed[0], armed[1], plan.armed_at_start),
    )


def ned_to_body(
    roll: FloatArray, pitch: FloatArray, yaw: FloatArray, vel_ned: FloatArray
) -> FloatArray:
    """NED velocity (g, 3) into the body frame (FRD) with ZYX Euler angles: v_b = R(roll,pitch,
    yaw)^T v_ned."""
    angles = np.stack([roll, pitch, yaw])  # (3, g)
    (cr, cp, cy), (sr, sp, sy) = np.cos(angles), np.sin(angles)
    vn, ve, vd = vel_ned[:, 0], vel_ned[:, 1], vel_ned[:, 2]
    u = cp * cy * vn + cp * sy * ve - sp * vd
    v = (sr * sp * cy - cr * sy) * vn + (sr * sp * sy + cr * cy) * ve + sr * cp * vd
    w = (cr * sp * cy + sr * sy) * vn + (cr * sp * sy - sr * cy) * ve + cr * cp * vd
    return np.stack([u, v, w], axis=1)


def assemble_states(
    t_grid: FloatArray, br: Brackets, plan: StatePlan
) -> tuple[FloatArray, npt.NDArray[np.int8]]:
    """States (g, F) at the grid times and a reason code per row (OK where it is a state).

    The one place where values are interpolated, gaps found, velocities rotated and the flight
    tested, for the batch path (``find_brackets`` on whole streams) and the streaming path (its
    buffers). A sample exactly on the point is taken as is; otherwise the value is linear between
    the bracketing samples, and the point is a gap when a stream has no bracket or one wider than
    ``max_gap_s``.
    """
    g = t_grid.shape[0]
    tg = t_grid[:, None]
    exact = br.has_b & (br.t_b == tg)  # (g, S)
    inner = br.has_a & br.has_b & ~exact
    ok = exact | (inner & ((br.t_b - br.t_a) <= plan.max_gap_s))
    w = np.where(inner, (tg - br.t_a) / np.where(inner, br.t_b - br.t_a, 1.0), 1.0)
    widths = plan.widths
    vals = np.where(
        np.repeat(exact, widths, axis=1),
        br.v_b,
        br.v_a + (br.v_b - br.v_a) * np.repeat(w, widths, axis=1),
    )  # (g, C)
    vals[~np.repeat(ok, widths, axis=1)] = np.nan
    valid = ok.all(axis=1)
    roll, pitch, yaw = vals[:, 0], vals[:, 1], vals[:, 2]
    rotors = vals[:, plan.rotor_columns]
    states = np.empty((g, len(FEATURES_BASE) + rotors.shape[1]))
    states[:, 0:3] = vals[:, 6:9]  # pn, pe, pd
    states[:, 3:6] = vals[:, 0:3]  # roll, pitch, yaw
    states[:, [3, 5]] = wrap_pi(vals[:, [0, 2]])
    states[:, 6:9] = ned_to_body(roll, pitch, yaw, vals[:, 9:12])  # u, v, w
    states[:, 9:12] = vals[:, 3:6]  # p, q, r
    states[:, 12:] = rotors
    with np.errstate(invalid="ignore"):
        spinning = rotors.sum(axis=1) > plan.spin_threshold * rotors.shape[1]  # mean above
    reason = np.full(g, OK, dtype=np.int8)
    reason[~spinning] = STOPPED
    reason[~br.armed] = DISARMED
    reason[~valid] = GAP
    return states, reason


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
    t_grid = grid_times(k_first, k_stop, cfg.rate_hz)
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
    )
    for w in warnings:
        logger.info("%s", w)
    return timeline
