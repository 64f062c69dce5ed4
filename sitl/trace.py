"""The simulator's output for one flight: what the physics fills and the log writer / live vehicle read.

All arrays are sampled at ``rate_hz`` (the trace rate, default 100 Hz, a divisor of the physics
rate); the log writer decimates them to ArduPilot's logging rates. SI units, NED world frame,
FRD body frame, radians. ``t_s`` is log time: 0 at the log's first record.

Producer: ``sitl.sim.simulate(specs)`` and ``sitl.sim.Simulator(specs).snapshot()`` (same field
names, flight axis first). What the fields hold:
- ``armed`` is False for the first ~1 s (on the ground, disarmed), then True; trajectory flights
  land and disarm (EV 11) before the end. ``events``: (t_s, 10 armed / 11 disarmed).
- ``modes``: (t_s, mode) with 0 STABILIZE at t=0, 4 GUIDED (hover, paper) or 3 AUTO (trajectory,
  random) at arming, 9 LAND when the landing starts.
- ``rate_out`` columns: roll, pitch, yaw mixer inputs (-1..1), throttle (0..1) = RATE ROut/POut/
  YOut/AOut. ``pwm_us``: motor outputs in motor order. ``esc_rpm``: 0 when the motor is stopped.
- ``params``: FRAME_CLASS, FRAME_TYPE, SERVOn_FUNCTION (33..), MOT_*, ATC_*, PSC_*, BATT_*, ...
- ``label``: frame, rotor_count, faults [{rotor, kind, severity, onset_s, blades}], seed, mission,
  wind, duration_s, physics_hz, airframe (AirframeParams.to_dict(), with ``id``), flight (per-flight
  variation draws), realism (``sitl.effects.Realism``: the effects on and their draws).
- ``accel_body_mps2``: with frame vibration, the accelerometer as ArduCopter reports and logs it
  (after INS_ACCEL_FILTER); VIBE comes from the unfiltered one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass
class FlightTrace:
    frame: str  # monitor.pipeline.frames name, e.g. "hexa-x"
    rate_hz: float
    t_s: Array  # (n,)
    # truth
    pos_ned_m: Array  # (n, 3)
    vel_ned_mps: Array  # (n, 3)
    euler_rad: Array  # (n, 3) roll, pitch, yaw
    rates_body_radps: Array  # (n, 3) p, q, r
    # estimator: EKF-like outputs per core (truth plus correlated errors)
    ekf_pos_ned_m: Array  # (cores, n, 3)
    ekf_vel_ned_mps: Array  # (cores, n, 3)
    ekf_euler_rad: Array  # (cores, n, 3)
    ekf_gyro_bias_radps: Array  # (cores, n, 3)
    # controller
    des_euler_rad: Array  # (n, 3)
    des_rates_radps: Array  # (n, 3)
    rates_meas_radps: Array  # (n, 3) filtered gyro as the rate controller sees it (RATE R/P/Y)
    rate_out: Array  # (n, 4) roll, pitch, yaw, throttle mixer inputs (RATE ROut/POut/YOut/AOut)
    # sensors
    gyro_radps: Array  # (n, 3)
    accel_body_mps2: Array  # (n, 3) specific force, vibration included
    vibe_mps2: Array  # (n, 3) VIBE-style vibration level
    # actuators and power
    rotor_rpm: Array  # (n, R) true rotor speed
    esc_rpm: Array  # (n, R) ESC telemetry: quantised and noisy
    pwm_us: Array  # (n, R) motor outputs
    battery_v: Array  # (n,)
    battery_a: Array  # (n,)
    battery_mah: Array  # (n,)
    armed: npt.NDArray[np.bool_]  # (n,)
    events: list[tuple[float, int]] = field(default_factory=list)  # (t_s, ArduPilot EV id)
    modes: list[tuple[float, int]] = field(default_factory=list)  # (t_s, ArduCopter mode number)
    params: dict[str, float] = field(default_factory=dict)  # PARM records to write
    label: dict[str, Any] = field(default_factory=dict)  # the label file's content
