"""Missions: random waypoint missions vary speed, heading and altitude, and the vehicle flies them."""

from __future__ import annotations

import math

import numpy as np

from sitl.effects import Effects
from sitl.mission import build_plan
from sitl.sim import Simulator
from sitl.spec import FlightSpec

CLEAN = Effects.none()  # the physics without the realism effects


def test_random_missions_vary_waypoints_speed_and_heading() -> None:
    plans = [build_plan("random", 600.0, np.random.default_rng(s)) for s in range(40)]
    waypoints = [len(p.end) - 1 for p in plans]  # after the take-off
    assert min(waypoints) >= 3 and max(waypoints) <= 10 and len(set(waypoints)) >= 5
    speeds = np.concatenate([p.speed[1:] for p in plans])
    assert speeds.min() >= 1.0 and speeds.max() <= 8.0 and speeds.std() > 1.5
    yaws = np.concatenate([p.yaw[1:] for p in plans])
    assert np.ptp(yaws) > 1.8 * math.pi  # headings all round
    alts = np.concatenate([[-e[2] for e in p.end] for p in plans])
    assert alts.min() >= 3.0 and alts.max() <= 20.0
    for p in plans:  # heading along each leg
        for a, b, yaw in zip(p.start[1:], p.end[1:], p.yaw[1:], strict=True):
            assert math.isclose(yaw, math.atan2(b[1] - a[1], b[0] - a[0]), abs_tol=1e-9)


def test_random_missions_are_flown_on_track() -> None:
    duration = 25.0
    specs = [
        FlightSpec(effects=CLEAN, duration_s=duration, mission="random", seed=s) for s in (1, 3)
    ]
    sim = Simulator(specs, record=True)
    sim.step(int(duration * sim.physics_hz))
    for i, tr in enumerate(sim.traces()):
        rows = np.flatnonzero(tr.t_s >= 4.0)[::10]
        ref = np.stack([sim.mission.reference(float(tr.t_s[k]))[0][:, i] for k in rows])
        err = np.linalg.norm(tr.pos_ned_m[rows] - ref, axis=1)
        assert err.max() < 1.0, (i, err.max())
        assert np.linalg.norm(tr.vel_ned_mps[rows, :2], axis=1).max() > 1.0  # it went somewhere
        assert np.degrees(np.abs(tr.euler_rad[rows, :2])).max() < 30.0  # ANGLE_MAX
