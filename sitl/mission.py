"""Missions as tables of straight segments flown with trapezoidal speed profiles (ArduCopter's
WPNAV_SPEED / WPNAV_ACCEL, stopping at each waypoint), evaluated for all flights at once.

Every flight starts on the ground, disarmed, at the origin: disarmed until ``t_arm_s``, armed at
idle on the ground until ``t_takeoff_s``, then the segments (take-off first). A mission that lands
ends with a descent below ground level; the land detector disarms the vehicle on touchdown.

- ``hover``: take off to 3-6 m and hold.
- ``paper``: take off, climb 2 m, 5 m forward along the heading, descend 2 m, hold (PAPER.md).
- ``trajectory``: take off to 5-15 m (lower for short flights), cruise legs at 3-8 m/s, return,
  descend, land.
- ``random``: 3-10 random waypoints, speeds 1-8 m/s, altitudes 3-20 m, headings along the legs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from monitor.errors import ConfigError

MISSIONS = ("hover", "paper", "trajectory", "random")
T_ARM_S = 1.0
T_TAKEOFF_S = 2.0
SPEED_UP_MPS = 2.5  # WPNAV_SPEED_UP
SPEED_DN_MPS = 1.5  # WPNAV_SPEED_DN
LAND_SPEED_MPS = 0.5  # LAND_SPEED
ACCEL_XY_MPS2 = 2.5  # WPNAV_ACCEL
ACCEL_Z_MPS2 = 1.0  # WPNAV_ACCEL_Z


@dataclass
class Plan:
    """One flight's segments (filled by the builders below)."""

    heading_rad: float
    start: list[np.ndarray] = field(default_factory=list)
    end: list[np.ndarray] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    accel: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    hold_s: list[float] = field(default_factory=list)  # pause after arriving
    lands: bool = False

    @property
    def here(self) -> np.ndarray:
        return self.end[-1] if self.end else np.zeros(3)

    def go(
        self,
        to: np.ndarray,
        speed: float,
        accel: float,
        hold_s: float = 0.5,
        yaw: float | None = None,
    ) -> None:
        self.start.append(self.here.copy())
        self.end.append(np.asarray(to, float))
        self.speed.append(speed)
        self.accel.append(accel)
        self.yaw.append(self.heading_rad if yaw is None else yaw)
        self.hold_s.append(hold_s)


def _seg_time(length: float, v: float, a: float) -> float:
    if length <= 0:
        return 0.0
    if length < v * v / a:
        return 2 * math.sqrt(length / a)
    return v / a + length / v


def _elapsed(p: Plan) -> float:
    return sum(
        _seg_time(float(np.linalg.norm(e - s)), v, a) + h
        for s, e, v, a, h in zip(p.start, p.end, p.speed, p.accel, p.hold_s, strict=True)
    )


def build_plan(mission: str, duration_s: float, rng: np.random.Generator) -> Plan:
    if mission not in MISSIONS:
        raise ConfigError(f"mission: {mission!r}; choose {', '.join(MISSIONS)}")
    heading = float(rng.uniform(-math.pi, math.pi))
    p = Plan(heading)
    budget = duration_s - T_TAKEOFF_S
    if mission in ("hover", "paper"):
        alt = float(rng.uniform(3.0, 6.0))
        p.go(np.array([0, 0, -alt]), SPEED_UP_MPS, ACCEL_Z_MPS2, hold_s=1.0)
        if mission == "paper":
            fwd = np.array([math.cos(heading), math.sin(heading), 0.0])
            p.go(p.here + [0, 0, -2.0], SPEED_UP_MPS, ACCEL_Z_MPS2)
            p.go(p.here + 5.0 * fwd, float(rng.uniform(1.5, 3.0)), ACCEL_XY_MPS2)
            p.go(p.here + [0, 0, 2.0], SPEED_DN_MPS, ACCEL_Z_MPS2)
        return p
    if mission == "trajectory":
        return _trajectory(p, duration_s, budget, heading, rng)
    return _random(p, budget, rng)


def _trajectory(
    p: Plan, duration_s: float, budget: float, heading: float, rng: np.random.Generator
) -> Plan:
    """Climb, cruise legs of 5-40 m that leave time to return and land, return, land."""
    alt = float(rng.uniform(5.0, float(np.clip(duration_s / 4.0, 6.0, 15.0))))
    p.go(np.array([0, 0, -alt]), SPEED_UP_MPS, ACCEL_Z_MPS2, hold_s=2.0)
    descent_s = (alt - 2.0) / SPEED_DN_MPS + 2.0 / LAND_SPEED_MPS + 3.0
    yaw = heading
    while True:
        speed = float(rng.uniform(3.0, 8.0))
        yaw = yaw + float(rng.choice([-1, 1]) * rng.uniform(math.pi / 4, math.pi * 0.75))
        leg = float(rng.uniform(10.0, 40.0))
        placed = False
        while leg >= 5.0 and not placed:
            to = p.here + leg * np.array([math.cos(yaw), math.sin(yaw), 0.0])
            home = np.array([0.0, 0.0, p.here[2]])
            back = _seg_time(float(np.linalg.norm(home - to)), 4.0, ACCEL_XY_MPS2) + 2.0
            if (
                _elapsed(p) + _seg_time(leg, speed, ACCEL_XY_MPS2) + 1.0 + back + descent_s
                <= budget
            ):
                p.go(to, speed, ACCEL_XY_MPS2, hold_s=1.0, yaw=yaw)
                placed = True
            leg *= 0.5
        if not placed:
            break
    home = np.array([0.0, 0.0, p.here[2]])
    d = home - p.here
    p.go(
        home,
        4.0,
        ACCEL_XY_MPS2,
        hold_s=2.0,
        yaw=math.atan2(d[1], d[0]) if np.linalg.norm(d) > 1 else None,
    )
    p.go(np.array([0, 0, -2.0]), SPEED_DN_MPS, ACCEL_Z_MPS2, hold_s=0.0, yaw=p.yaw[-1])
    p.go(np.array([0, 0, 0.5]), LAND_SPEED_MPS, ACCEL_Z_MPS2, hold_s=1e6, yaw=p.yaw[-1])
    p.lands = True
    return p


def _random(p: Plan, budget: float, rng: np.random.Generator) -> Plan:
    """3-10 waypoints at 1-8 m/s and 3-20 m, yaw along each leg."""
    alt = float(rng.uniform(3.0, 20.0))
    p.go(np.array([0, 0, -alt]), SPEED_UP_MPS, ACCEL_Z_MPS2, hold_s=1.0)
    for _ in range(int(rng.integers(3, 11))):
        to = np.array([*rng.uniform(-40, 40, 2), -rng.uniform(3.0, 20.0)])
        d = to - p.here
        speed = float(rng.uniform(1.0, 8.0))
        t = _seg_time(float(np.linalg.norm(d)), speed, ACCEL_XY_MPS2)
        if _elapsed(p) + t > budget:
            break
        p.go(
            to,
            speed,
            ACCEL_XY_MPS2,
            hold_s=float(rng.uniform(0.0, 3.0)),
            yaw=math.atan2(d[1], d[0]),
        )
    return p


class MissionTable:
    """All flights' segments as (S, F) arrays; ``reference(t)`` gives target position, velocity,
    acceleration (3, F) and yaw (F,) at time t."""

    def __init__(self, plans: list[Plan]):
        f = len(plans)
        s = max(len(p.start) for p in plans) + 1
        self.p0 = np.zeros((3, s, f))
        self.dir = np.zeros((3, s, f))
        self.length = np.zeros((s, f))
        self.vpk = np.ones((s, f))
        self.acc = np.ones((s, f))
        self.tacc = np.zeros((s, f))
        self.tmove = np.zeros((s, f))
        self.t0 = np.full((s, f), np.inf)
        self.yaw = np.zeros((s, f))
        self.lands = np.array([p.lands for p in plans])
        self.land_start_s = np.full(f, np.inf)
        for i, p in enumerate(plans):
            t = T_TAKEOFF_S
            n = len(p.start)
            for j in range(n):
                d = p.end[j] - p.start[j]
                length = float(np.linalg.norm(d))
                v, a = p.speed[j], p.accel[j]
                vpk = min(v, math.sqrt(max(length, 0.0) * a))
                self.p0[:, j, i] = p.start[j]
                self.dir[:, j, i] = d / length if length > 0 else 0.0
                self.length[j, i] = length
                self.vpk[j, i] = max(vpk, 1e-6)
                self.acc[j, i] = a
                self.tacc[j, i] = vpk / a
                self.tmove[j, i] = _seg_time(length, v, a)
                self.t0[j, i] = t
                self.yaw[j, i] = p.yaw[j]
                if p.lands and j == n - 1:
                    self.land_start_s[i] = t
                t += self.tmove[j, i] + p.hold_s[j]
            # a final zero-length hold so the index never runs past the table
            self.p0[:, n:, i] = p.end[-1][:, None]
            self.yaw[n:, i] = p.yaw[-1]
            self.t0[n:, i] = t if n < s else np.inf
            self.t0[n + 1 :, i] = np.inf
        self.heading = np.array([p.heading_rad for p in plans])
        self._cols = np.arange(f)

    def reference(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        j = np.maximum((self.t0 <= t_s).sum(axis=0) - 1, 0)  # (F,)
        c = self._cols
        tau = np.clip(t_s - self.t0[j, c], 0.0, None)
        a, vpk, ta, tm, length = (
            self.acc[j, c],
            self.vpk[j, c],
            self.tacc[j, c],
            self.tmove[j, c],
            self.length[j, c],
        )
        tau = np.minimum(tau, tm)
        tail = tm - tau
        s = np.where(
            tau < ta,
            0.5 * a * tau * tau,
            np.where(
                tail < ta, length - 0.5 * a * tail * tail, 0.5 * a * ta * ta + vpk * (tau - ta)
            ),
        )
        v = np.where(tau < ta, a * tau, np.where(tail < ta, a * tail, vpk))
        acc = np.where(tau < ta, a, np.where(tail < ta, -a, 0.0))
        moving = (tau < tm) & (length > 0)
        v = np.where(moving, v, 0.0)
        acc = np.where(moving, acc, 0.0)
        d = self.dir[:, j, c]
        pos = self.p0[:, j, c] + d * s
        return pos, d * v, d * acc, self.yaw[j, c]
