"""The shared arithmetic of both pipelines: grid, cleaning, unwrapping, brackets, interpolation.

The batch path (``build_timeline``) and
the streaming path (``monitor.pipeline.window.StreamingPipeline``) both call ``clean_stream``,
``unwrap_continue``, ``grid_times`` and ``assemble_states``; they differ only in how they find
the samples that bracket each grid point (``find_brackets`` on whole streams, the streaming
path's buffers). Every grid row depends only on the samples that bracket it, so both paths give
the same states. The state layout (``FEATURES_BASE`` then one channel per rotor) is defined
here, next to the code that fills it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal

import numpy as np
import numpy.typing as npt

from monitor.pipeline.config import PipelineConfig

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
RotorChannel = Literal["rpm", "pwm"]


def channel_unit(channel: str) -> str:
    """The unit of a rotor channel's values: "rpm" for ESC rpm, "us" for motor outputs."""
    return "rpm" if channel == "rpm" else "us"


FEATURES_BASE = ("pn", "pe", "pd", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r")
POSITION_IDX = (0, 1, 2)
YAW_IDX = 5

# Streams and fields the state needs (besides the rotor streams, which depend on the channel kind).
ATTITUDE_FIELDS = ("roll", "pitch", "yaw")
RATES_FIELDS = ("p", "q", "r")
EKF_FIELDS = ("pn", "pe", "pd", "vn", "ve", "vd")

# Why a grid point is not a state (codes in ``assemble_states``' reason array).
OK, GAP, DISARMED, STOPPED = 0, 1, 2, 3
REASONS = {OK: "ok", GAP: "gap", DISARMED: "disarmed", STOPPED: "rotors stopped"}

_TWO_PI = 2.0 * math.pi


def wrap_pi(x: FloatArray) -> FloatArray:
    """Angles to [-pi, pi)."""
    return np.asarray(np.remainder(x + math.pi, _TWO_PI) - math.pi, dtype=np.float64)


def wrap_pi_inplace(x: FloatArray) -> None:
    """``x[...] = wrap_pi(x)`` in place, with the same floats.

    Where ``y = x + pi`` lies in (-2 pi, 4 pi) (differences of wrapped angles always do),
    ``remainder(y, 2 pi)`` is ``y + 2 pi`` below 0 (numpy's own correction of ``fmod``), ``y - 2 pi``
    from 2 pi (exact: Sterbenz), else ``y``: two masked adds instead of the slow ``remainder``.
    """
    np.add(x, math.pi, out=x)
    if x.size and -_TWO_PI < float(x.min()) and float(x.max()) < 2.0 * _TWO_PI:
        np.add(x, _TWO_PI, out=x, where=x < 0.0)
        np.subtract(x, _TWO_PI, out=x, where=x >= _TWO_PI)
    else:
        np.remainder(x, _TWO_PI, out=x)
    np.subtract(x, math.pi, out=x)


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
        also: Sequence[tuple[tuple[str, str], ...]] = (),
    ) -> StatePlan:
        """The plan for ``sources``; ``also``: the rotor sources of the log's later motor maps,
        whose fields are read (and cleaned) too, so that ``with_sources`` can switch to them."""
        fields: dict[str, tuple[str, ...]] = {
            "attitude": ATTITUDE_FIELDS,
            "rates": RATES_FIELDS,
            "ekf": EKF_FIELDS,
        }
        for stream, name in [*sources, *(src for later in also for src in later)]:
            if name not in fields.get(stream, ()):
                fields[stream] = fields.get(stream, ()) + (name,)
        spin = cfg.spin_rpm if rotor_channel == "rpm" else cfg.spin_pwm_us
        return cls(rotor_channel, sources, fields, armed_at_start, cfg.max_gap_s, spin)

    @property
    def rotor_count(self) -> int:
        return len(self.rotor_sources)

    def with_sources(self, sources: tuple[tuple[str, str], ...]) -> StatePlan:
        """The same plan with another motor map (its sources among ``fields``)."""
        missing = [src for src in sources if src[1] not in self.fields.get(src[0], ())]
        if missing:
            raise ValueError(f"rotor sources {missing} are not in the plan's fields")
        return replace(self, rotor_sources=sources)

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
