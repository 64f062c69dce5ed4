"""Airframes: the reference F550 hexacopter of the paper, and a fleet drawn around it.

Every number is derived in ``sitl/README.md`` (section "Airframe parameters"). Per-motor values are
tuples in ArduPilot motor order (motor 1 first). Motor positions come from ArduPilot's
``AP_MotorsMatrix.cpp`` ``add_motor(motor, angle_deg, ...)`` angles, clockwise from the nose, so that
the normalised roll/pitch factors they imply equal ``monitor.pipeline.frames`` (checked by a test).

Two levels of variation:
- between airframes (``draw_airframes(K, airframe_seed)``): mass, CG offset, per-motor thrust and
  torque constants, motor time constants, arm length and angle tolerances, residual imbalance;
- between flights of one airframe (``sitl.sim`` draws them from the flight's seed): battery charge and
  internal resistance, payload, CG shift, air density, sensor noise, mission, wind.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name


def _table_angles(frame: str) -> tuple[float, ...]:
    """The arm angles of a frame whose table is built from them (``monitor.pipeline.frames``)."""
    angles = [m.angle_deg for m in frame_by_name(frame).motors]
    if any(a is None for a in angles):
        raise ConfigError(f"frame {frame!r}: its table gives no motor angles")
    return tuple(float(a) for a in angles if a is not None)


# add_motor angles (degrees clockwise from the nose) in motor-number order, AP_MotorsMatrix.cpp
MOTOR_ANGLES_DEG: dict[str, tuple[float, ...]] = {
    "quad-x": (45.0, -135.0, -45.0, 135.0),
    "hexa-x": (90.0, -90.0, -30.0, 150.0, 30.0, -150.0),
    "hexa-plus": (0.0, 180.0, -120.0, 60.0, -60.0, 120.0),
    # the octa frames' table gives the angles (``monitor.pipeline.frames``); octa-quad-X's coaxial
    # pairs share an arm, the lower rotor's loss in the upper one's wake not modelled
    **{name: _table_angles(name) for name in ("octa-x", "octa-quad-x")},
}

GRAVITY_MPS2 = 9.80665
RHO_SEA_LEVEL = 1.225  # kg/m^3, ISA

# APC 10x3.8 SF static coefficients (UIUC propeller database, about 4000-6000 rpm)
PROP_CT = 0.115
PROP_CP = 0.048
PROP_D_M = 0.254


def _kt(ct: float, d_m: float) -> float:
    """Thrust constant in N/(rad/s)^2 from C_T = T/(rho n^2 D^4), n in rev/s."""
    return ct * RHO_SEA_LEVEL * d_m**4 / (4.0 * math.pi**2)


def _kq(cp: float, d_m: float) -> float:
    """Torque constant in N m/(rad/s)^2 from C_P = P/(rho n^3 D^5), Q = P/Omega."""
    return cp / (2.0 * math.pi) * RHO_SEA_LEVEL * d_m**5 / (4.0 * math.pi**2)


@dataclass(frozen=True)
class AirframeParams:
    """One physical vehicle. Tuples are per motor, in ArduPilot motor-number order."""

    id: str
    frame: str
    mass_kg: float
    inertia_kgm2: tuple[float, float, float]  # Ixx, Iyy, Izz about the CG (FRD)
    arm_m: tuple[float, ...]  # centre to motor axis
    arm_angle_deg: tuple[float, ...]  # clockwise from the nose, incl. tolerance
    rotor_height_m: float  # rotor plane above the CG (positive up)
    cg_offset_m: tuple[float, float, float]  # CG relative to the geometric centre (FRD)
    kt: tuple[float, ...]  # N/(rad/s)^2 at sea-level density
    kq: tuple[float, ...]  # N m/(rad/s)^2 at sea-level density
    motor_tau_s: tuple[float, ...]  # motor+ESC first-order time constant
    imbalance_kgm: tuple[float, ...]  # residual static imbalance of each propeller
    prop_d_m: float
    blades: int
    blade_mass_kg: float
    rotor_inertia_kgm2: float  # propeller + motor bell
    omega_max_radps: float  # loaded rotor speed at full output and MOT_BAT_VOLT_MAX
    motor_kv: float
    rotor_drag_ns: float  # in-plane drag per (rad/s * m/s)
    translational_lift_per_mps2: float  # thrust fraction gained per (m/s)^2 in-plane airspeed
    body_cda_m2: tuple[float, float, float]  # drag area per body axis
    battery_cells: int
    battery_capacity_mah: float
    battery_r_ohm: float  # pack + wiring internal resistance
    avionics_a: float  # constant current drawn besides the motors
    motor_efficiency: float  # shaft power / electrical power (motor and ESC)

    @property
    def rotor_count(self) -> int:
        return len(self.kt)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: what goes into the label file's ``airframe`` entry."""
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    def motor_xyz_m(self) -> np.ndarray:
        """(R, 3) rotor hub positions relative to the CG, FRD."""
        a = np.radians(np.asarray(self.arm_angle_deg))
        arm = np.asarray(self.arm_m)
        xyz = np.stack([arm * np.cos(a), arm * np.sin(a), np.full_like(a, -self.rotor_height_m)], 1)
        return xyz - np.asarray(self.cg_offset_m)[None, :]


def reference_airframe(frame: str = "hexa-x") -> AirframeParams:
    """The paper's vehicle: F550, ~2 kg, APC 10x3.8 SF, 920 KV motors, 3S 5000 mAh."""
    if frame not in MOTOR_ANGLES_DEG:
        raise ConfigError(f"frame: {frame!r} not simulated; choose {', '.join(MOTOR_ANGLES_DEG)}")
    n = frame_by_name(frame).rotor_count
    angles = MOTOR_ANGLES_DEG[frame]
    mass = {4: 1.6, 6: 2.0, 8: 2.6}[n]
    # six 80 g motor+ESC+prop stations at 0.275 m plus a 0.008/0.012 kg m^2 central body
    ring = (0.080 * n) * 0.275**2
    inertia = (0.5 * ring + 0.008, 0.5 * ring + 0.008, ring + 0.012)
    return AirframeParams(
        id="ref",
        frame=frame,
        mass_kg=mass,
        inertia_kgm2=inertia,
        arm_m=(0.275,) * n,
        arm_angle_deg=angles,
        rotor_height_m=0.03,
        cg_offset_m=(0.0, 0.0, 0.0),
        kt=(_kt(PROP_CT, PROP_D_M),) * n,
        kq=(_kq(PROP_CP, PROP_D_M),) * n,
        motor_tau_s=(0.04,) * n,
        imbalance_kgm=(2e-7,) * n,
        prop_d_m=PROP_D_M,
        blades=2,
        blade_mass_kg=0.007,
        rotor_inertia_kgm2=9.5e-5,
        omega_max_radps=890.0,
        motor_kv=920.0,
        rotor_drag_ns=8e-5,
        translational_lift_per_mps2=0.003,
        body_cda_m2=(0.04, 0.04, 0.08),
        battery_cells=3,
        battery_capacity_mah=5000.0,
        battery_r_ohm=0.03,
        avionics_a=0.6,
        motor_efficiency=0.72,
    )


def draw_airframes(
    k: int, airframe_seed: int, frame: str = "hexa-x", base: AirframeParams | None = None
) -> list[AirframeParams]:
    """K airframes around ``base`` (default the reference), ids ``af<seed>-<i>``; deterministic."""
    if k < 1:
        raise ConfigError(f"airframes: need at least 1, got {k}")
    base = base or reference_airframe(frame)
    n = base.rotor_count
    out = []
    for i in range(k):
        rng = np.random.default_rng([airframe_seed, i, 0xAF])
        mscale = float(rng.uniform(0.9, 1.1))
        cg_xy = np.clip(rng.normal(0.0, 0.005, 2), -0.010, 0.010)
        cg_z = float(rng.uniform(-0.005, 0.005))
        out.append(
            replace(
                base,
                id=f"af{airframe_seed}-{i}",
                mass_kg=base.mass_kg * mscale,
                inertia_kgm2=tuple(float(x * mscale) for x in base.inertia_kgm2),  # type: ignore[arg-type]
                arm_m=tuple(float(a * rng.uniform(0.99, 1.01)) for a in base.arm_m),
                arm_angle_deg=tuple(float(a + rng.uniform(-1.0, 1.0)) for a in base.arm_angle_deg),
                cg_offset_m=(float(cg_xy[0]), float(cg_xy[1]), cg_z),
                kt=tuple(float(x * rng.uniform(0.97, 1.03)) for x in base.kt),
                kq=tuple(float(x * rng.uniform(0.97, 1.03)) for x in base.kq),
                motor_tau_s=tuple(float(rng.uniform(0.03, 0.05)) for _ in range(n)),
                imbalance_kgm=tuple(float(rng.uniform(0.5, 2.0) * 2e-7) for _ in range(n)),
            )
        )
    return out


@dataclass
class FlightVariation:
    """The per-flight variation of one airframe (drawn from the flight's seed, always on)."""

    payload_scale: float
    cg_shift_m: tuple[float, float, float]
    rho_kgm3: float
    soc0: float
    battery_r_scale: float
    noise_scale: float


CG_SPREAD_M = 0.002  # per-flight CG shift: standard deviation per axis, clipped at twice it


def draw_variation(rng: np.random.Generator, cg_spread_m: float | None = None) -> FlightVariation:
    """One flight's variation. ``cg_spread_m``: another standard deviation of the horizontal CG
    shift (clipped at twice it), drawn after the default draws, which stay as they are (data sets
    of the default spread are unchanged)."""
    cg = np.clip(rng.normal(0.0, CG_SPREAD_M, 3), -2 * CG_SPREAD_M, 2 * CG_SPREAD_M)
    var = FlightVariation(
        payload_scale=float(rng.uniform(0.95, 1.05)),
        cg_shift_m=(float(cg[0]), float(cg[1]), float(cg[2])),
        rho_kgm3=float(rng.uniform(1.15, 1.25)),
        soc0=float(rng.uniform(0.85, 1.0)),
        battery_r_scale=float(rng.uniform(0.8, 1.3)),
        noise_scale=float(rng.uniform(0.8, 1.2)),
    )
    if cg_spread_m is not None:
        xy = np.clip(rng.normal(0.0, cg_spread_m, 2), -2 * cg_spread_m, 2 * cg_spread_m)
        var = replace(var, cg_shift_m=(float(xy[0]), float(xy[1]), var.cg_shift_m[2]))
    return var
