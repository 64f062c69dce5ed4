"""What makes a simulated vehicle look like a real one: the physical effects a real ArduCopter log
shows, each with a switch (``Effects``), drawn per vehicle and per flight (``draw_realism``) across
the range of the real logs in ``../shared/data/real_logs`` (``fdi-sitl realism`` measures them).

- ``vibration``: rotor-harmonic excitation (1x from imbalance, blade-pass) and broadband rotor
  turbulence through the frame's lightly damped modes (one per axis), reaching the gyro and the
  accelerometer at the IMU rate (``FrameVibration``), then ArduCopter's filters and the rate
  loop, so that the motor outputs carry the noise the rate controller makes of it; the rate-loop
  tune differs per vehicle (ATC_RAT_*_P/I/D as tuning leaves them); a share of the vehicles is
  quiet (``QUIET_SHARE``).
- ``asymmetry``: per-motor ESC offset and gain, tangential motor tilt and a frame twist (yaw
  moments), propeller spread, a vehicle CG offset.
- ``battery``: voltage compensation off on some vehicles (MOT_BAT_VOLT_MAX 0), a polarisation
  (RC) element of the pack beside its internal resistance (the sag that grows over minutes).
- ``estimator``: a fast velocity error of the EKF (the 10 Hz step noise of real XKF1) and errors
  correlated between the two cores (they fuse the same GPS and barometer).
- ``log_format``: three IMU instances and VIBE per IMU, log instants that slip by a scheduler tick
  (9.5-9.9 Hz streams), 1-2 ms timing jitter, an occasional gap, an ArduCopter 4.x parameter set.
- ``pilot``: stick activity in position-hold hovers (slow velocity and yaw-rate inputs).
- ``airflow``: the unsteady aerodynamic moments of a real airframe (its own recirculating wake,
  rotor-airframe interference, the air moving round it): a slow roll, pitch and yaw moment of a
  few seconds' correlation that the rate loop's I term follows, so that each motor's share of the
  effort wanders over tens of seconds as a real vehicle's does (8-12 us of 10 s mean on the real
  quads, against 1-2 us without it).
- ``cut``: a cut propeller as the real logs show it (``TaperedBladeFaults``): a tapered, twisted
  blade loses less thrust than a constant-chord one, so a 25 mm cut on a 10-inch propeller raises
  its motor's output by about 65-75 us, and a cut on all blades is rebalanced (no VIBE rise).
- ``idle``: a flying motor turned down to MOT_SPIN_MIN keeps spinning at the speed its ESC gives
  that output (a quarter of full speed, ``sitl.control.SPIN_MIN_SPEED``, rising with the output),
  where ArduPilot's thrust curve alone gives zero thrust and zero speed; a motor that then dies
  reads its RPM fall to zero.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from monitor.errors import ConfigError
from sitl.airframe import GRAVITY_MPS2
from sitl.faults import REBALANCE_RESIDUAL, SPEED_GAIN, FaultSpec, PhysicalFaults, RotorFactors

GYRO_FILTER_HZ = 20.0  # INS_GYRO_FILTER default
EFFECT_NAMES = (
    "vibration",
    "asymmetry",
    "battery",
    "estimator",
    "log_format",
    "pilot",
    "cut",
    "airflow",
    "idle",
)


@dataclass(frozen=True)
class Effects:
    """Which realism effects are on (all by default)."""

    vibration: bool = True
    asymmetry: bool = True
    battery: bool = True
    estimator: bool = True
    log_format: bool = True
    pilot: bool = True
    cut: bool = True
    airflow: bool = True
    idle: bool = True

    @staticmethod
    def none() -> Effects:
        return Effects(**{n: False for n in EFFECT_NAMES})

    @staticmethod
    def without(names: str | tuple[str, ...]) -> Effects:
        """Every effect but ``names`` (comma-separated text or a tuple; "all" turns all off)."""
        items = tuple(x.strip() for x in names.split(",")) if isinstance(names, str) else names
        items = tuple(x for x in items if x)
        if "all" in items:
            return Effects.none()
        bad = [x for x in items if x not in EFFECT_NAMES]
        if bad:
            raise ConfigError(f"realism effect: {bad[0]!r}; choose from {', '.join(EFFECT_NAMES)}")
        return replace(Effects(), **{n: False for n in items})

    @property
    def any_on(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


# -- per-vehicle and per-flight draws ----------------------------------------------------------
@dataclass
class Realism:
    """One flight's realism draws (recorded in its label under ``realism``)."""

    effects: dict[str, bool]
    frame_hz: tuple[float, ...] = ()  # the frame's roll, pitch and yaw modes seen by the IMU
    frame_zeta: float = 0.0
    gyro_vib_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # broadband, rms at hover
    gyro_harm_dps: float = 0.0  # rotor-harmonic gyro amplitude at hover, per rotor
    coupling_seed: int = 0  # draws the coupling of each rotor's harmonics into each axis
    accel_vib_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rms at hover, per axis
    rate_p_scale: float = 1.0
    rate_i_scale: float = 1.0
    rate_d_scale: float = 1.0
    quiet: bool = False  # a vehicle with a fraction of the others' vibration (``QUIET_SHARE``)
    esc_offset_us: tuple[float, ...] = ()
    esc_gain: tuple[float, ...] = ()
    motor_tilt_deg: tuple[float, ...] = ()  # tangential, twist included
    prop_scale: tuple[float, ...] = ()
    cg_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    compensation: bool = True  # MOT_BAT_VOLT_MAX set (else 0)
    polar_r_ohm: float = 0.0
    polar_tau_s: float = 60.0
    capacity_scale: float = 1.0  # the pack's capacity over the airframe's
    ekf_vel_fast_mps: float = 0.0
    ekf_core_corr: float = 0.0
    log_slip_p: float = 0.0  # chance of each of 3 scheduler ticks of overrun per log instant
    log_jitter_ms: float = 0.0  # per-record timing noise beside the overruns
    log_gap_s: tuple[float, float] = (0.0, 0.0)  # start, length
    log_seed: int = 0
    pilot: tuple[tuple[float, float, float], ...] = ()  # (amplitude, hz, phase) of vn, ve, yaw
    # slow aerodynamic moments: rms of roll, pitch (over m g arm) and yaw (over the rotors'
    # reaction torque at hover), and their correlation time
    airflow_moment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airflow_tau_s: float = 1.0

    def to_label(self) -> dict[str, Any]:
        d = asdict(self)
        return {
            k: [round(float(x), 6) for x in np.ravel(v)]
            if isinstance(v, tuple | list)
            else (round(v, 6) if isinstance(v, float) else v)
            for k, v in d.items()
        }


QUIET_SHARE = 0.15  # of vehicles
QUIET_LEVEL = (0.15, 0.4)  # of the vibration the others see


def _vibration(rng: np.random.Generator, r: Realism) -> None:
    roll_hz = float(rng.uniform(40.0, 80.0))
    r.frame_zeta = float(rng.uniform(0.05, 0.2))
    # the level is drawn as the rate the rate controller sees (a share of RATE R/P), then
    # raised by what INS_GYRO_FILTER takes off at each mode's frequency
    seen = float(rng.uniform(3.8, 5.6))
    spread = rng.uniform(0.9, 1.1, 2)
    r.gyro_harm_dps = float(rng.uniform(2.0, 8.0))
    r.accel_vib_mps2 = (rng.uniform(2.0, 4.5), rng.uniform(3.0, 6.0), rng.uniform(5.0, 13.0))
    r.rate_p_scale = float(rng.uniform(0.7, 1.3))
    r.rate_i_scale = r.rate_p_scale
    r.rate_d_scale = float(rng.uniform(0.35, 1.1))
    r.coupling_seed = int(rng.integers(0, 2**31))
    # a frame is not symmetric (arm lengths, battery and landing-gear mounts): its roll, pitch
    # and yaw modes lie apart, so the IMU log's aliases of them (a mode near a multiple of the
    # 25 Hz log rate folds to below 2 Hz) rarely coincide on every axis
    r.frame_hz = (roll_hz, *(float(x) for x in roll_hz * rng.uniform(0.75, 1.33, 2)))
    # a quiet vehicle (a soft-mounted flight controller, balanced propellers: the andy and
    # discuss 0036 quads, RCOU steps of 7-10 us) has a fraction of the vibration; drawn from
    # the vehicle's coupling seed, so the draws that follow are those of every other vehicle
    qrng = np.random.default_rng([r.coupling_seed, 0x9E7])
    r.quiet = bool(qrng.uniform() < QUIET_SHARE)
    if r.quiet:
        k = float(qrng.uniform(*QUIET_LEVEL))
        seen *= k
        r.gyro_harm_dps *= k
        r.accel_vib_mps2 = tuple(k * x for x in r.accel_vib_mps2)
    gain = [seen * math.hypot(1.0, hz / GYRO_FILTER_HZ) for hz in r.frame_hz]
    r.gyro_vib_dps = (gain[0] * spread[0], gain[1] * spread[1], 0.5 * gain[2])


def _asymmetry(rng: np.random.Generator, r: Realism, rotors: int) -> None:
    r.esc_offset_us = tuple(np.clip(rng.normal(0.0, 12.0, rotors), -30.0, 30.0))
    r.esc_gain = tuple(rng.uniform(0.98, 1.02, rotors))
    # each motor tilted 0.5-2.5 deg in a random direction (its tangential part makes a yaw
    # moment), plus a frame twist common to all arms
    tilt = rng.uniform(0.1, 0.9, rotors) * np.cos(rng.uniform(0, 2 * math.pi, rotors))
    r.motor_tilt_deg = tuple(tilt + rng.normal(0.0, 0.15))
    r.prop_scale = tuple(rng.uniform(0.96, 1.04, rotors))
    cg = np.clip(rng.normal(0.0, 0.006, 2), -0.015, 0.015)
    r.cg_offset_m = (float(cg[0]), float(cg[1]), 0.0)


def _battery(rng: np.random.Generator, r: Realism) -> None:
    r.compensation = bool(rng.uniform() < 0.5)
    r.polar_r_ohm = float(rng.uniform(0.008, 0.015))
    r.polar_tau_s = float(rng.uniform(60.0, 180.0))
    r.capacity_scale = float(rng.uniform(0.8, 0.95))


def _log_format(rng: np.random.Generator, r: Realism, duration_s: float) -> None:
    r.log_slip_p = float(rng.uniform(0.1, 0.3))
    r.log_jitter_ms = float(rng.uniform(0.05, 0.2))
    if rng.uniform() < 0.05:
        r.log_gap_s = (float(rng.uniform(0.3, 0.8) * duration_s), float(rng.uniform(1.0, 10.0)))
    r.log_seed = int(rng.integers(0, 2**31))


def _pilot(rng: np.random.Generator, r: Realism) -> None:
    comps = []
    for amp in (0.05, 0.05, math.radians(0.5)):  # vn, ve (m/s), yaw rate (rad/s) per component
        for _ in range(3):
            comps.append(
                (
                    float(amp * rng.uniform(0.3, 1.0)),
                    float(rng.uniform(0.03, 0.3)),
                    float(rng.uniform(0, 2 * math.pi)),
                )
            )
    r.pilot = tuple(comps)


# rms of the slow aerodynamic moments at the middle of the draw: roll and pitch over m g arm,
# yaw over the rotors' summed reaction torque at hover (fitted so that the 10 s means of the
# motor outputs wander by the real quads' 8-12 us, ``fdi-sitl realism``)
AIRFLOW_MOMENT = np.array([0.028, 0.028, 0.033])
AIRFLOW_TAU_S = (2.0, 8.0)


def draw_realism(
    flight_rng: np.random.Generator,
    vehicle_rng: np.random.Generator,
    effects: Effects,
    rotors: int,
    duration_s: float,
) -> Realism:
    """One flight's draws: vehicle properties from ``vehicle_rng`` (the same for every flight of one
    drawn airframe), flight properties from ``flight_rng``. Each group is drawn whether or not its
    effect is on, so switching one effect off leaves the others' draws as they are."""
    r = Realism(effects=asdict(effects))
    steps = (
        ("vibration", lambda: _vibration(vehicle_rng, r)),
        ("asymmetry", lambda: _asymmetry(vehicle_rng, r, rotors)),
        ("battery", lambda: _battery(vehicle_rng, r)),
        ("log_format", lambda: _log_format(flight_rng, r, duration_s)),
        ("pilot", lambda: _pilot(flight_rng, r)),
    )
    blank = Realism(effects=asdict(effects))
    for name, draw in steps:
        draw()
        if not getattr(effects, name):
            _reset(r, blank, name)
    vel = float(flight_rng.uniform(0.007, 0.025))
    corr = float(flight_rng.uniform(0.6, 0.9))
    if effects.estimator:
        r.ekf_vel_fast_mps, r.ekf_core_corr = vel, corr
    level = float(np.exp(flight_rng.uniform(math.log(0.6), math.log(1.6))))  # per flight
    moment = AIRFLOW_MOMENT * level * flight_rng.uniform(0.7, 1.3, 3)
    tau = float(flight_rng.uniform(*AIRFLOW_TAU_S))
    if effects.airflow:
        r.airflow_moment, r.airflow_tau_s = tuple(float(x) for x in moment), tau
    return r


_GROUPS = {
    "vibration": (
        "frame_hz",
        "frame_zeta",
        "gyro_vib_dps",
        "gyro_harm_dps",
        "accel_vib_mps2",
        "rate_p_scale",
        "rate_i_scale",
        "rate_d_scale",
        "quiet",
    ),
    "asymmetry": ("esc_offset_us", "esc_gain", "motor_tilt_deg", "prop_scale", "cg_offset_m"),
    "battery": ("compensation", "polar_r_ohm", "polar_tau_s", "capacity_scale"),
    "log_format": ("log_slip_p", "log_jitter_ms", "log_gap_s", "log_seed"),
    "pilot": ("pilot",),
}


def _reset(r: Realism, blank: Realism, group: str) -> None:
    for name in _GROUPS[group]:
        setattr(r, name, getattr(blank, name))


# -- the frame's vibration at the IMU ----------------------------------------------------------
def resonator_coeffs(hz: np.ndarray, zeta: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """y[k] = a1 y[k-1] + a2 y[k-2] + b u[k]: a second-order mode (poles of the continuous one),
    b set so that unit white u gives unit-variance y."""
    w = 2 * math.pi * hz
    rad = np.exp(-zeta * w * dt)
    theta = w * dt * np.sqrt(1 - zeta**2)
    a1, a2 = 2 * rad * np.cos(theta), -(rad**2)
    var = (1 - a2) / ((1 + a2) * ((1 - a2) ** 2 - a1**2))
    return a1, a2, 1.0 / np.sqrt(var)


class FrameVibration:
    """Gyro and accelerometer vibration of F flights at the IMU rate, scaled by rotor speed squared
    over its hover value. Gyro: broadband rotor turbulence through the frame mode (per axis) plus
    the rotor harmonics (1x and blade-pass, with a random per-rotor coupling of each vehicle).
    Accelerometer: the rotor harmonics and broadband (``ACCEL_POWER_SHARE``), at a per-axis
    level."""

    def __init__(self, draws: list[Realism], dt: float, rotors: int) -> None:
        f = len(draws)
        hz = np.array([d.frame_hz or (40.0, 40.0, 40.0) for d in draws]).T  # (3, F)
        zeta = np.array([d.frame_zeta or 0.1 for d in draws])
        a1, a2, b = resonator_coeffs(hz, zeta, dt)
        self.a1, self.a2 = a1.astype(np.float32), a2.astype(np.float32)  # float32: fast, ample
        self.b = (b * np.radians(np.array([d.gyro_vib_dps for d in draws]).T)).astype(np.float32)
        self.y1 = np.zeros((3, f), np.float32)
        self.y2 = np.zeros((3, f), np.float32)
        harm = np.radians(np.array([d.gyro_harm_dps for d in draws]))
        acc = np.array([d.accel_vib_mps2 for d in draws]).T  # (3, F)
        # coupling of each rotor's 1x and blade-pass terms (columns r and R + r) into the gyro
        # axes (rows 0-2) and the accelerometer axes (rows 3-5)
        w = np.stack(
            [
                np.random.default_rng([d.coupling_seed, 0xF1B]).normal(0, 1, (6, 2 * rotors))
                for d in draws
            ],
            axis=-1,
        ) / math.sqrt(rotors)
        w[:3] *= harm
        w[3:] *= acc[:, None, :]
        w[3:, :rotors] *= math.sqrt(2 * ACCEL_POWER_SHARE[0])  # each term has variance 1/2
        w[3:, rotors:] *= math.sqrt(2 * ACCEL_POWER_SHARE[1])
        self.w = w.astype(np.float32)
        self.accel_white = (acc * math.sqrt(ACCEL_POWER_SHARE[2])).astype(np.float32)

    def step(
        self, cos_ph: np.ndarray, load: np.ndarray, noise: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """cos_ph (R, F) rotor phases' cosines, load (R, F) each rotor's thrust over its share of
        the weight (the blade loading drives the vibration), noise (6, F) standard normals.
        Returns gyro (3, F) rad/s and accel (3, F) m/s^2."""
        om2_ratio = load.astype(np.float32, copy=False)
        cos_ph = cos_ph.astype(np.float32, copy=False)  # float32 already from the physics step
        scale = om2_ratio.mean(axis=0)
        y = self.a1 * self.y1 + self.a2 * self.y2 + self.b * noise[:3]
        self.y2, self.y1 = self.y1, y
        c = cos_ph * om2_ratio
        terms = np.concatenate([c, (2.0 * cos_ph * c - om2_ratio)])  # 1x and 2x (blade pass)
        h = np.einsum("arf,rf->af", self.w, terms)
        return y * scale + h[:3], h[3:] + self.accel_white * noise[3:] * scale


# shares of the accelerometer's vibration power: 1x (residual imbalance), blade pass, broadband
# (most of a frame's vibration is at the blade-pass frequency; little of it passes the filters)
ACCEL_POWER_SHARE = (0.05, 0.92, 0.03)


# -- the cut propeller as the real logs show it ------------------------------------------------
TAPER_THRUST_EXP = 1.7  # thrust kept by a blade cut at fraction f: (1-f)^k (constant chord: 3)
TAPER_TORQUE_EXP = 2.0  # (constant chord: 4)


class TaperedBladeFaults:
    """``PhysicalFaults`` with a tapered blade's tip loss: the outer span of a real propeller has a
    small chord and carries the tip losses, so cutting it costs less thrust than blade-element
    theory with a constant chord says; exponents fitted to the rrc quad's 25 mm cut (+65-75 us on
    the cut motor). Other kinds go to ``PhysicalFaults``."""

    def __init__(self) -> None:
        self._base = PhysicalFaults()

    def factors(
        self, fault: FaultSpec, blades: int, blade_mass_kg: float, radius_m: float
    ) -> RotorFactors:
        if fault.kind != "tip_loss":
            return self._base.factors(fault, blades, blade_mass_kg, radius_m)
        s = float(fault.severity)
        share = 1.0 / blades if fault.blades == "one" else 1.0
        thrust = 1.0 - share * (1.0 - (1.0 - s) ** TAPER_THRUST_EXP)
        torque = 1.0 - share * (1.0 - (1.0 - s) ** TAPER_TORQUE_EXP)
        speed = 1.0 + SPEED_GAIN * (1.0 - torque)
        # the cut tip of a tapered blade is light: a third of a constant-chord tip's mass
        imb = blade_mass_kg * s * (1.0 - 0.5 * s) * radius_m / 3.0
        base = self._base.factors(fault, blades, blade_mass_kg, radius_m)
        if fault.blades != "one":
            imb *= REBALANCE_RESIDUAL
        return RotorFactors(
            thrust,
            torque,
            speed,
            imb,
            base.aero_imbalance * (1 - thrust) / max(1 - base.thrust, 1e-9),
        )


# -- wiring into the simulator -----------------------------------------------------------------
def vehicle_rng(flight_seed: int, airframe_id: str | None) -> np.random.Generator:
    """The generator of a vehicle's realism draws: per drawn airframe (its id), or per flight for
    the reference airframe."""
    if airframe_id is None or airframe_id == "ref":
        return np.random.default_rng([flight_seed, 5, 0x51])
    key = [int(b) for b in airframe_id.encode("utf-8")]
    return np.random.default_rng([*key, 0xB1D])


def apply_asymmetry(v: Any, draws: list[Realism], airframes: list[Any]) -> None:
    """Propeller spread, ESC gains and the yaw moment of tilted motors on a ``Vehicle``."""
    r = v.rotor_count
    ones = np.ones(r)
    prop = np.array([d.prop_scale or ones for d in draws]).T  # (R, F)
    v.kt = v.kt * prop
    v.kq = v.kq * prop
    v.esc_gain = np.array([d.esc_gain or ones for d in draws]).T
    tilt = np.radians(np.array([d.motor_tilt_deg or np.zeros(r) for d in draws]).T)
    arm = np.array([a.arm_m for a in airframes]).T
    v.tilt_yaw_m = arm * np.sin(tilt)
    v.update_faults()


def apply_battery(v: Any, draws: list[Realism]) -> None:
    """The pack's polarisation element and capacity on a ``Vehicle``."""
    v.polar_r = np.array([d.polar_r_ohm for d in draws]) * v.cells / 3.0
    v.polar_tau_s = np.array([d.polar_tau_s for d in draws])
    v.capacity_ah = v.capacity_ah * np.array([d.capacity_scale for d in draws])


PILOT_RAMP_S = (6.0, 10.0)  # stick activity fades in after the take-off


def pilot_table(draws: list[Realism]) -> np.ndarray:
    """(3, 9, F): amplitude, frequency and phase of the pilot's components (vn, ve, yaw rate)."""
    rows = [np.array(d.pilot).reshape(-1, 3) if d.pilot else np.zeros((9, 3)) for d in draws]
    return np.stack(rows, axis=-1).transpose(1, 0, 2)


def pilot_offsets(
    table: np.ndarray,
    t: float,
    idx: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_yaw: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference of the flights ``idx`` (the hover flights; ``table`` holds their columns)
    moved by the pilot's stick inputs: a velocity and yaw rate of a few slow sines, and their
    integrals on position and yaw."""
    amp, hz, ph = table
    w = 2 * math.pi * np.maximum(hz, 1e-6)
    rate = (amp * np.sin(w * t + ph)).reshape(3, 3, -1).sum(axis=1)  # (3, H)
    integ = (amp / w * (np.cos(ph) - np.cos(w * t + ph))).reshape(3, 3, -1).sum(axis=1)
    lo, hi = PILOT_RAMP_S
    k = min(1.0, max(0.0, (t - lo) / (hi - lo)))
    ref_pos, ref_vel, ref_yaw = ref_pos.copy(), ref_vel.copy(), ref_yaw.copy()
    ref_vel[:2, idx] += k * rate[:2]
    ref_pos[:2, idx] += k * integ[:2]
    ref_yaw[idx] += k * integ[2]
    return ref_pos, ref_vel, ref_yaw


class AirflowMoments:
    """The slow aerodynamic moments of F flights (body roll, pitch, yaw in N m): per axis, a
    first-order Gauss-Markov process (exact discretisation) through a second first-order lag of
    the same time constant, so that the moment has a bounded rate of change (the air does not
    jerk the frame: the rate loop sees a smooth load, not white torque noise), scaled to unit
    variance (the cascade of two equal lags on unit-variance noise keeps half of it) and per
    flight. ``step`` takes (3, F) standard normals."""

    def __init__(self, draws: list[Realism], v: Any, airframes: list[Any], dt: float) -> None:
        weight = v.mass * GRAVITY_MPS2
        arm = np.array([a.arm_m for a in airframes]).mean(axis=-1)
        yaw_torque = v.kq.sum(axis=0) * weight / v.kt.sum(axis=0)  # reaction torque at hover
        level = np.array([d.airflow_moment for d in draws]).T  # (3, F)
        self.scale = math.sqrt(2.0) * level * np.stack([weight * arm, weight * arm, yaw_torque])
        tau = np.array([d.airflow_tau_s for d in draws])
        self.a = np.exp(-dt / tau)
        self.b = np.sqrt(1.0 - self.a**2)
        self.x = np.zeros_like(self.scale)
        self.y = np.zeros_like(self.scale)

    def step(self, noise: np.ndarray, airborne: np.ndarray) -> np.ndarray:
        """The moments after one step (zero on the ground: the air acts on a flying vehicle)."""
        self.x *= self.a
        self.x += self.b * noise
        self.y += (1.0 - self.a) * (self.x - self.y)
        return self.scale * self.y * airborne
