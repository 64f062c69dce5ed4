"""The log-format effect (``sitl.effects``): what a real ArduCopter 4.x log does to its records.

- Log instants come from the vehicle's scheduler: a stream of rate ``hz`` is written every 1/hz,
  late by 0-3 ticks of the 400 Hz loop (each with probability ``log_slip_p``), so 10 Hz streams
  run at 9.8-9.95 Hz with 1.3-2 ms of interval jitter, as real 4.x logs do; streams of one rate
  share their instants (one loop writes them). The value logged is the trace sample at the instant
  (no averaging), so a 10 Hz log aliases as a vehicle's does.
- Each record's TimeUS carries a little more noise (``log_jitter_ms``).
- An occasional gap (``log_gap_s``: start, length) with no streaming record.
- Three IMU instances (the second and third with their own bias and noise) and VIBE per IMU.

Every draw is a function of the log's seed, the stream and the record's time (a hash), so a log
written chunk by chunk equals one written at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

IMU_INSTANCES = 3
SCHED_TICK_S = 0.0025  # the 400 Hz main loop
OVERRUN_TICKS = 3  # a log instant is late by 0-3 loop ticks
STREAMING = frozenset({"ATT", "RATE", "XKF1", "XKF4", "ESC", "RCOU", "BAT", "IMU", "VIBE"})
_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def hash_uniform(seed: int, salt: int, keys: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """Uniform (0, 1) numbers, one per key: splitmix64 of (seed, salt, key)."""
    x = keys.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    x ^= np.uint64((seed * 0x2545F4914F6CDD1D + salt * 0x5851F42D4C957F2D) & 0xFFFFFFFFFFFFFFFF)
    x ^= x >> np.uint64(30)
    x *= np.uint64(0xBF58476D1CE4E5B9)
    x ^= x >> np.uint64(27)
    x *= np.uint64(0x94D049BB133111EB)
    x ^= x >> np.uint64(31)
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53) + 0.5 / 2**53


def hash_normal(seed: int, salt: int, keys: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    u1, u2 = hash_uniform(seed, salt, keys), hash_uniform(seed, salt + 7919, keys)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2 * math.pi * u2)


@dataclass
class _Schedule:
    next_s: float = 0.0
    count: int = 0


class LogShape:
    """The log-format effect for one log (the label's ``realism`` entry)."""

    def __init__(self, realism: Mapping[str, Any], start_us: int) -> None:
        self.start_us = int(start_us)  # TimeUS of log time 0
        self.seed = int(realism.get("log_seed", 0))
        self.slip_p = float(realism.get("log_slip_p", 0.0))
        self.jitter_us = float(realism.get("log_jitter_ms", 0.0)) * 1e3  # per record
        gap = list(realism.get("log_gap_s", [0.0, 0.0]))
        self.gap_s = (float(gap[0]), float(gap[0]) + float(gap[1]))
        self._sched: dict[float, _Schedule] = {}
        rng = np.random.default_rng([self.seed, 0x1A0])
        self.gyro_bias = rng.normal(0.0, 0.002, (IMU_INSTANCES, 3))
        self.accel_bias = rng.normal(0.0, 0.08, (IMU_INSTANCES, 3))
        self.vibe_scale = rng.uniform(0.8, 1.25, (IMU_INSTANCES, 3))
        self.vibe_scale[0] = 1.0

    def pick(
        self, t_s: npt.NDArray[np.float64], hz: float
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]:
        """The log instants of rate ``hz`` in this chunk: the trace index of each (the sample at
        or just before it) and its time."""
        sc = self._sched.setdefault(hz, _Schedule(next_s=float(t_s[0])))
        out: list[float] = []
        while sc.next_s <= t_s[-1] + 1e-9:
            n = 256
            keys = np.arange(sc.count, sc.count + n, dtype=np.int64)
            over = sum(
                hash_uniform(self.seed, int(hz * 1000) + 17 * j, keys) < self.slip_p
                for j in range(OVERRUN_TICKS)
            )
            steps = 1.0 / hz + SCHED_TICK_S * over
            times = sc.next_s + np.concatenate([[0.0], np.cumsum(steps)[:-1]])
            k = int((times <= t_s[-1] + 1e-9).sum())
            out.extend(times[:k].tolist())
            sc.count += k
            sc.next_s = float(times[k]) if k < n else float(times[-1] + steps[-1])
        times_s = np.asarray(out, dtype=np.float64)
        idx = np.searchsorted(t_s, times_s + 1e-9, side="right") - 1
        return np.clip(idx, 0, len(t_s) - 1).astype(np.intp), times_s

    def shape(self, block: Any) -> Any:
        """Jitter on a streaming block's times, and the gap's records dropped."""
        if block.name not in STREAMING or len(block.time_us) == 0:
            return block
        t = block.time_us
        salt = sum(ord(ch) * 31**i for i, ch in enumerate(block.name)) & 0xFFFF
        u = hash_uniform(self.seed, salt, t)
        t = t + np.rint((u - 0.5) * math.sqrt(12.0) * self.jitter_us).astype(np.int64)
        keep = np.ones(len(t), bool)
        if self.gap_s[1] > self.gap_s[0]:
            ts = (block.time_us - self.start_us) / 1e6
            keep = ~((ts >= self.gap_s[0]) & (ts < self.gap_s[1]))
        cols = {k: (v[keep] if np.ndim(v) else v) for k, v in block.columns.items()}
        return type(block)(block.name, t[keep], cols)

    def imu_instances(self, block: Any) -> list[Any]:
        """IMU 1 and 2 beside IMU 0: their own bias and noise."""
        out = [block]
        for k in range(1, IMU_INSTANCES):
            cols = dict(block.columns)
            cols["I"] = k
            for j, ax in enumerate("XYZ"):
                key = block.time_us + j
                cols[f"Gyr{ax}"] = (
                    block.columns[f"Gyr{ax}"]
                    + self.gyro_bias[k, j]
                    + 0.003 * hash_normal(self.seed, 100 * k + j, key)
                )
                cols[f"Acc{ax}"] = (
                    block.columns[f"Acc{ax}"]
                    + self.accel_bias[k, j]
                    + 0.03 * hash_normal(self.seed, 100 * k + 10 + j, key)
                )
            out.append(type(block)(block.name, block.time_us + 5 * k, cols))
        return out

    def vibe_instances(self, block: Any) -> list[Any]:
        """VIBE of each IMU: the mounting of each sees its own share of the frame's vibration."""
        out = [block]
        for k in range(1, IMU_INSTANCES):
            cols = dict(block.columns)
            cols["IMU"] = k
            for j, ax in enumerate("XYZ"):
                cols[f"Vibe{ax}"] = block.columns[f"Vibe{ax}"] * self.vibe_scale[k, j]
            out.append(type(block)(block.name, block.time_us + 5 * k, cols))
        return out
