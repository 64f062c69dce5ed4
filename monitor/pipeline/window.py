"""Windows of states: the batch path (``windows``) and the streaming path (``StreamingPipeline``).

Both use the same code: ``monitor.pipeline.timeline``'s cleaning, unwrapping, grid and ``assemble_states``
for the states, and ``relative_windows`` for the window transform (position N, E, D and yaw taken
relative to the window's first state, yaw difference wrapped to [-pi, pi)). No normalisation here:
its constants belong to the model (``monitor.model.infer``). ``tests/monitor/test_streaming_identity.py``
feeds the same logs both ways and compares every window.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from monitor.errors import ConfigError
from monitor.logs.logdata import LogData, Sample
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import Frame, detect_frame
from monitor.pipeline.params import ParamTimeline
from monitor.pipeline.resample import (
    GAP,
    OK,
    POSITION_IDX,
    REASONS,
    YAW_IDX,
    Brackets,
    FloatArray,
    RotorChannel,
    StatePlan,
    armed_at,
    assemble_states,
    grid_index_first,
    grid_times,
    unwrap_continue,
    wrap_pi_inplace,
)
from monitor.pipeline.timeline import (
    ARMED,
    MotorEpoch,
    Timeline,
    armed_at_start,
    build_timeline,
    choose_rotor_channel,
    feature_names,
    heartbeat_type,
    motor_epochs,
    rotor_sources,
)

logger = logging.getLogger(__name__)

_CHUNK = 128  # windows made relative at a time: the float64 temporaries stay in cache


@dataclass
class Windows:
    x: npt.NDArray[np.float32]  # (W, T, F) relative windows
    t_end_s: FloatArray  # (W,) log time of each window's last state
    segment: npt.NDArray[np.int64]  # (W,) index of the timeline segment it comes from

    def __len__(self) -> int:
        return int(self.x.shape[0])


def relative_windows(x: FloatArray) -> npt.NDArray[np.float32]:
    """Windows (..., T, F) float64 -> float32 with position and yaw relative to the first state."""
    out = np.empty(x.shape, dtype=np.float32)
    relative_into(out, x)
    return out


def relative_into(
    out: npt.NDArray[np.float32], x: FloatArray, x32: npt.NDArray[np.float32] | None = None
) -> None:
    """Write the relative windows of ``x`` (..., T, F) into ``out`` (same shape, float32).

    One cast copy of everything, then the position and yaw columns again from their float64
    differences to the first state (each rounded once as it is stored; yaw wrapped to [-pi, pi)
    in one float64 buffer first): the same floats whether ``x`` is one window (streaming) or a
    strided view of a segment (batch).
    ``x32``, when given, is ``x`` already cast to float32 (the batch path casts each segment's
    states once, not every window's copy of them): the same floats, a cheaper copy.
    """
    out[...] = x if x32 is None else x32  # (..., T, F) float64 -> float32, rounded once
    first = x[..., :1, :]  # (..., 1, F)
    for i in POSITION_IDX:  # float64 differences, each rounded once to float32 as it is stored
        np.subtract(x[..., i], first[..., i], out=out[..., i])
    diff = np.empty(x.shape[:-1], dtype=np.float64)  # (..., T) the yaw differences
    np.subtract(x[..., YAW_IDX], first[..., YAW_IDX], out=diff)
    wrap_pi_inplace(diff)
    out[..., YAW_IDX] = diff


def windows(timeline: Timeline, cfg: PipelineConfig | None = None) -> Windows:
    """Every window of ``cfg.window`` consecutive states within a segment, every ``cfg.stride``."""
    cfg = cfg or PipelineConfig()
    if not math.isclose(cfg.rate_hz, timeline.rate_hz):
        raise ConfigError(
            f"pipeline.rate_hz: {cfg.rate_hz:g} Hz, but the timeline was built at "
            f"{timeline.rate_hz:g} Hz"
        )
    t_len, n_feat = cfg.window, len(timeline.feature_names)
    counts = [
        (len(seg) - t_len) // cfg.stride + 1 if len(seg) >= t_len else 0
        for seg in timeline.segments
    ]
    x = np.empty((sum(counts), t_len, n_feat), dtype=np.float32)  # (W, T, F)
    ends: list[FloatArray] = [np.zeros(0)]
    segs: list[npt.NDArray[np.int64]] = [np.zeros(0, dtype=np.int64)]
    at = 0
    for i, (seg, n) in enumerate(zip(timeline.segments, counts, strict=True)):
        if n == 0:
            continue
        view = np.lib.stride_tricks.sliding_window_view(seg.states, t_len, axis=0)  # (n', F, T)
        view = view.transpose(0, 2, 1)[:: cfg.stride]  # (n, T, F), no copy
        view32 = np.lib.stride_tricks.sliding_window_view(
            seg.states.astype(np.float32), t_len, axis=0
        ).transpose(0, 2, 1)[:: cfg.stride]  # (n, T, F), the states cast once
        for a in range(0, n, _CHUNK):  # bounded float64 temporaries on long logs
            b = min(a + _CHUNK, n)
            relative_into(x[at + a : at + b], view[a:b], view32[a:b])
        ends.append(seg.t_s[t_len - 1 :: cfg.stride][:n].copy())
        segs.append(np.full(n, i, dtype=np.int64))
        at += n
    return Windows(x, np.concatenate(ends), np.concatenate(segs))


def log_windows(path: str | Path, cfg: PipelineConfig | None = None) -> tuple[Timeline, Windows]:
    """A log file -> its timeline and windows (training's dataset builder uses this)."""
    from monitor.logs.readers import load_log

    cfg = cfg or PipelineConfig()
    timeline = build_timeline(load_log(path), cfg)
    return timeline, windows(timeline, cfg)


class _Buffer:
    """Recent cleaned samples of one stream (the bracket of the next grid point onwards)."""

    __slots__ = ("t", "rows", "last_t", "prev_raw", "prev_unw")

    def __init__(self) -> None:
        self.t: list[float] = []
        self.rows: list[list[float]] = []
        self.last_t: float | None = None
        self.prev_raw: list[float] | None = None  # attitude: last raw roll, yaw
        self.prev_unw: list[float] = [0.0, 0.0]  # attitude: last unwrapped roll, yaw

    def arrays(self, width: int) -> tuple[FloatArray, FloatArray]:
        if not self.t:
            return np.zeros(0), np.zeros((0, width))
        return np.asarray(self.t, dtype=np.float64), np.asarray(self.rows, dtype=np.float64)


class StreamingPipeline:
    """Samples one by one -> states on the reference grid -> a ring buffer of the last states.

    ``push(sample)`` returns the number of new states; ``window()`` gives the newest (T, F)
    window once the buffer holds T consecutive states. A gap, disarming or stopped rotors empty
    the ring buffer (as they split the batch timeline); out-of-order or duplicate timestamps and
    samples with NaN or missing fields are counted in ``dropped`` and ignored. Samples are
    expected in time order across streams (as a log or a live link delivers them); a stream that
    stays silent for more than ``max_gap_s`` while others go on makes the grid points meanwhile
    gaps, so memory stays bounded. ``stale_streams()`` names the inputs that are missing or late.
    """

    def __init__(
        self,
        frame: Frame,
        rotor_channel: RotorChannel,
        cfg: PipelineConfig | None = None,
        *,
        params: Mapping[str, float] | None = None,
        sources: tuple[tuple[str, str], ...] | None = None,
        armed_at_start: bool = False,
        motor_epochs: Sequence[MotorEpoch] = (),
    ) -> None:
        self.cfg = cfg or PipelineConfig()
        if motor_epochs and sources is None:
            sources = motor_epochs[0].sources
        if rotor_channel not in ("rpm", "pwm"):
            raise ConfigError(f"rotor_channel must be 'rpm' or 'pwm' (got {rotor_channel!r})")
        if sources is None:
            sources, notes = rotor_sources(frame, rotor_channel, params or {})
            for note in notes:
                logger.info("%s", note)
        if len(sources) != frame.rotor_count:
            raise ConfigError(
                f"{len(sources)} rotor sources for frame {frame.name} ({frame.rotor_count} rotors)"
            )
        self.frame = frame
        self.rotor_channel: RotorChannel = rotor_channel
        self.feature_names = feature_names(frame.rotor_count)
        later = [e.sources for e in motor_epochs[1:]]
        self._plan = StatePlan.make(rotor_channel, sources, self.cfg, armed_at_start, later)
        # the motor map of each epoch: grid points from _epoch_starts[e - 1] on use _plans[e]
        self._plans = [self._plan, *(self._plan.with_sources(src) for src in later)]
        self._epoch_starts = [e.t_start_s for e in motor_epochs[1:]]
        self._zeros = [[0.0] * len(f) for f in self._plan.fields.values()]
        self._capacity = 2 * self.cfg.window
        self.dropped: dict[str, int] = {
            "nan": 0,
            "missing_field": 0,
            "duplicate": 0,
            "out_of_order": 0,
        }
        self.ignored = 0  # samples of streams the state does not use
        self.states_total = 0
        self.reset()

    @classmethod
    def from_timeline(
        cls, timeline: Timeline, cfg: PipelineConfig | None = None
    ) -> StreamingPipeline:
        """The streaming twin of a batch timeline (same frame, rotor sources, arming state)."""
        return cls(
            timeline.frame,
            timeline.rotor_channel,
            cfg,
            sources=timeline.rotor_sources,
            armed_at_start=timeline.armed_at_start,
            motor_epochs=timeline.motor_epochs,
        )

    @classmethod
    def for_log(cls, log: LogData, cfg: PipelineConfig | None = None) -> StreamingPipeline:
        """For replaying a decoded log: frame, rotor channel and mapping as ``build_timeline``."""
        cfg = cfg or PipelineConfig()
        params = ParamTimeline.from_log(log)
        frame = detect_frame(params.initial, log.messages, heartbeat_type(log))
        channel, sources, _ = choose_rotor_channel(log, frame, cfg, params)
        epochs, _ = motor_epochs(frame, channel, params)
        return cls(
            frame,
            channel,
            cfg,
            sources=sources,
            armed_at_start=armed_at_start(log, params)[0],
            motor_epochs=epochs,
        )

    # -- state ---------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything (after a reconnect or a vehicle reboot: time starts again)."""
        self._buffers = {name: _Buffer() for name in self._plan.fields}
        self._armed = _Buffer()
        self._k_next: int | None = None  # the next grid point to decide
        self._t_next = math.inf  # its time
        self._t_now = -math.inf
        self._ring = np.zeros((self._capacity, len(self.feature_names)))
        self._ring_t = np.zeros(self._capacity)
        self._count = 0  # consecutive states held (may exceed capacity; the ring keeps the last)
        self._head = 0  # ring index of the next state
        self._epoch = 0  # the motor map of the last decided grid point
        self.reason = "waiting"  # why the last grid point was or was not a state

    def _clear_ring(self) -> None:
        self._count = 0
        self._head = 0

    @property
    def rotor_sources(self) -> tuple[tuple[str, str], ...]:
        """(stream, field) of each rotor, motor order, in the motor map of the newest state."""
        return self._plans[self._epoch].rotor_sources

    @property
    def armed(self) -> bool:
        """The newest arming state (before any arming sample: the plan's ``armed_at_start``)."""
        rows = self._armed.rows
        return bool(rows[-1][0] > 0.5) if rows else self._plan.armed_at_start

    @property
    def plan(self) -> StatePlan:
        """What the state reads: its streams, rotor sources and arming state at the start."""
        return self._plan

    @property
    def states_available(self) -> int:
        return min(self._count, self._capacity)

    @property
    def last_state_t_s(self) -> float | None:
        if self._count == 0:
            return None
        return float(self._ring_t[(self._head - 1) % self._capacity])

    @property
    def now_t_s(self) -> float | None:
        """Newest sample time seen (log / vehicle time)."""
        return None if self._t_now == -math.inf else self._t_now

    def stale_streams(self, now_t_s: float | None = None) -> tuple[str, ...]:
        """Required streams never seen or silent for more than ``max_gap_s`` (and ``armed`` when
        no arming state is known)."""
        now = self._t_now if now_t_s is None else now_t_s
        stale = [
            name
            for name, buf in self._buffers.items()
            if buf.last_t is None or now - buf.last_t > self.cfg.max_gap_s
        ]
        if self._armed.last_t is None and not self._plan.armed_at_start:
            stale.append(ARMED)
        return tuple(stale)

    # -- input ---------------------------------------------------------------------------

    def push(self, sample: Sample) -> int:
        """Take one sample; returns the number of new states it completed that the buffer holds
        (``window(back)`` for back < that number gives their windows, once T states are held)."""
        fields: tuple[str, ...]
        if sample.stream == ARMED:
            buf, fields = self._armed, ("armed",)
        elif sample.stream in self._buffers:
            buf, fields = self._buffers[sample.stream], self._plan.fields[sample.stream]
        else:
            self.ignored += 1
            return 0
        try:
            row = [float(sample.values[f]) for f in fields]
        except (KeyError, TypeError, ValueError):
            self._drop("missing_field", sample)
            return 0
        t = float(sample.t_s)
        if not math.isfinite(t + sum(row)):  # any NaN or infinity (or an absurd overflow)
            self._drop("nan", sample)
            return 0
        if buf.last_t is not None and t <= buf.last_t:
            self._drop("duplicate" if t == buf.last_t else "out_of_order", sample)
            return 0
        if sample.stream == "attitude":
            raw = [row[0], row[2]]
            if buf.prev_raw is None:
                unw = raw
            else:
                unw = [
                    float(unwrap_continue(np.array([raw[i]]), buf.prev_raw[i], buf.prev_unw[i])[0])
                    for i in (0, 1)
                ]
            buf.prev_raw, buf.prev_unw = raw, unw
            row[0], row[2] = unw
        buf.t.append(t)
        buf.rows.append(row)
        buf.last_t = t
        self._t_now = max(self._t_now, t)
        if sample.stream == "ekf" and self._k_next is None:
            self._set_next(grid_index_first(t, self.cfg.rate_hz))
        return self._advance()

    def _drop(self, why: str, sample: Sample) -> None:
        self.dropped[why] += 1
        logger.debug("dropped %s sample of %s at t=%s", why, sample.stream, sample.t_s)

    def _advance(self) -> int:
        """Decide every grid point that the samples so far settle; returns new states."""
        if self._k_next is None:
            self._trim()
            return 0
        k_before = self._k_next
        rate = self.cfg.rate_hz
        gap_s = self.cfg.max_gap_s
        # A stream's next sample may arrive up to max_gap_s behind the newest of the others
        # (live links are not exactly in time order), but not earlier than this horizon.
        horizon = self._t_now - gap_s
        t_min = math.inf
        lost_min = math.inf  # earliest last sample among streams silent past the horizon
        for b in self._buffers.values():
            last = -math.inf if b.last_t is None else b.last_t
            t_min = min(t_min, last)
            if horizon - last > gap_s:
                lost_min = min(lost_min, last)
        new = 0
        if t_min - self._t_next > 2 * gap_s + 1.0:
            # every stream jumped ahead at once (a gap, or a corrupt time): the points more than
            # a gap before the slowest stream's newest sample cannot be bracketed; skip them
            # without making each one (bounded time and memory whatever the jump)
            self._clear_ring()
            self.reason = REASONS[GAP]
            self._set_next(max(self._k_next, grid_index_first(t_min - 2 * gap_s, rate)))
        if t_min >= self._t_next:
            k_hi = math.floor(t_min * rate) + 2
            t_grid = grid_times(self._k_next, k_hi, rate)
            t_grid = t_grid[t_grid <= t_min]
            new += self._decide(t_grid)
            self._set_next(self._k_next + int(t_grid.shape[0]))
        # The stream holding the grid back is silent (or never seen) since before the horizon
        # by more than max_gap_s: its next sample can only come after the horizon and open a
        # gap, so the grid points before the horizon are gaps; decide them now.
        if lost_min <= t_min and self._t_next < horizon:
            k_stop = max(self._k_next, grid_index_first(horizon, rate) + 1)
            t_grid = grid_times(self._k_next, k_stop, rate)
            skipped = int(np.count_nonzero(t_grid < horizon))
            if skipped:
                self._clear_ring()
                new = 0
                self.reason = REASONS[GAP]
                self._set_next(self._k_next + skipped)
        if self._k_next != k_before:
            self._trim()
        return new

    def _set_next(self, k: int) -> None:
        self._k_next = k
        self._t_next = float(grid_times(k, k + 1, self.cfg.rate_hz)[0])

    def _decide(self, t_grid: FloatArray) -> int:
        """Decide the grid points ``t_grid``, each through the motor map of its epoch; a new
        map starts a new run of states (as it splits the batch timeline's segments)."""
        if t_grid.shape[0] == 0:
            return 0
        if not self._epoch_starts:
            return self._take(t_grid, self._plan, 0)
        epoch = np.searchsorted(np.asarray(self._epoch_starts), t_grid, side="right")
        cuts = [0, *(np.flatnonzero(np.diff(epoch)) + 1).tolist(), int(t_grid.shape[0])]
        new = 0
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            e = int(epoch[a])
            if e != self._epoch:
                self._epoch = e
                self._clear_ring()
                new = 0
            new = self._take(t_grid[a:b], self._plans[e], new)
        return new

    def _take(self, t_grid: FloatArray, plan: StatePlan, new: int) -> int:
        """States of ``t_grid`` into the ring; ``new`` counts the ring's new states so far."""
        states, reason = assemble_states(t_grid, self._brackets(t_grid), plan)
        for i in range(t_grid.shape[0]):
            self.reason = REASONS[int(reason[i])]
            if reason[i] != OK:
                self._clear_ring()
                new = 0
                continue
            self._ring[self._head] = states[i]
            self._ring_t[self._head] = t_grid[i]
            self._head = (self._head + 1) % self._capacity
            self._count += 1
            new += 1
            self.states_total += 1
        return new

    def _brackets(self, t_grid: FloatArray) -> Brackets:
        """The samples around each grid point, from the buffers (what ``find_brackets`` finds in
        whole streams: the last sample before the point and the first at or after it)."""
        t_a: list[list[float]] = []
        t_b: list[list[float]] = []
        has_a: list[list[bool]] = []
        has_b: list[list[bool]] = []
        v_a: list[list[float]] = []
        v_b: list[list[float]] = []
        for t in t_grid.tolist():
            ta, tb, ha, hb, va, vb = [], [], [], [], [], []
            for buf, zeros in zip(self._buffers.values(), self._zeros, strict=True):
                r = bisect.bisect_left(buf.t, t)
                a_ok, b_ok = r >= 1, r < len(buf.t)
                ta.append(buf.t[r - 1] if a_ok else 0.0)
                tb.append(buf.t[r] if b_ok else 0.0)
                ha.append(a_ok)
                hb.append(b_ok)
                va += buf.rows[r - 1] if a_ok else zeros
                vb += buf.rows[r] if b_ok else zeros
            t_a.append(ta)
            t_b.append(tb)
            has_a.append(ha)
            has_b.append(hb)
            v_a.append(va)
            v_b.append(vb)
        t_arm, v_arm = self._armed.arrays(1)
        return Brackets(
            np.array(t_a),
            np.array(t_b),
            np.array(has_a, dtype=np.bool_),
            np.array(has_b, dtype=np.bool_),
            np.array(v_a),
            np.array(v_b),
            armed_at(t_grid, t_arm, v_arm, self._plan.armed_at_start),
        )

    def _trim(self) -> None:
        """Keep, per stream, the last sample before the next grid point and everything after."""
        if self._k_next is None:
            # No EKF sample yet: the first grid point will come after the horizon (the first EKF
            # sample may be up to max_gap_s late), so keep the last sample before it and after.
            horizon = self._t_now - self.cfg.max_gap_s
            for buf in self._buffers.values():
                i = bisect.bisect_left(buf.t, horizon) - 1
                if i > 0:
                    del buf.t[:i], buf.rows[:i]
            i = bisect.bisect_right(self._armed.t, horizon) - 1
            if i > 0:
                del self._armed.t[:i], self._armed.rows[:i]
            return
        for buf in self._buffers.values():
            i = bisect.bisect_left(buf.t, self._t_next) - 1
            if i > 0:
                del buf.t[:i], buf.rows[:i]
        i = bisect.bisect_right(self._armed.t, self._t_next) - 1
        if i > 0:
            del self._armed.t[:i], self._armed.rows[:i]

    # -- output --------------------------------------------------------------------------

    def window(self, back: int = 0) -> npt.NDArray[np.float32] | None:
        """The (T, F) window ending ``back`` states before the newest; None until it is held."""
        t_len = self.cfg.window
        if back < 0 or self.states_available < t_len + back:
            return None
        end = self._head - back
        idx = np.arange(end - t_len, end) % self._capacity
        out: npt.NDArray[np.float32] = relative_windows(self._ring[idx][None])[0]
        return out

    def window_end_t_s(self, back: int = 0) -> float | None:
        if back < 0 or self.states_available < self.cfg.window + back:
            return None
        return float(self._ring_t[(self._head - 1 - back) % self._capacity])
