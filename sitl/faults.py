"""Rotor faults: blade-tip loss and motor loss of effectiveness, as multiplicative rotor factors.

Blade-tip loss of the outer fraction ``f`` of the span, on ``one`` blade or ``all`` blades of a
propeller (blade-element theory, constant chord, uniform inflow): the thrust of a span element goes
with r^2, so a blade keeps (1-f)^3 of its thrust and (1-f)^4 of its torque (drag moment goes with
r^3). Cutting ``B_cut`` of ``B`` blades scales the rotor by ``1 - B_cut/B * (1 - (1-f)^k)``.
The lighter load lets the open-loop ESC spin the motor a little faster: ``speed_gain`` times the
torque lost (DC motor with a ~20 % resistive voltage drop at hover, see README). A cut blade also
leaves a static mass imbalance (its lost tip mass at its radius) and an aerodynamic one (the
missing thrust of one blade as an in-plane force); a propeller cut on all blades is rebalanced as
in the paper, leaving ``REBALANCE_RESIDUAL`` of the one-blade imbalance.

Loss of effectiveness ``s`` (``loe``): the motor delivers ``1-s`` of its thrust at a given command
(worn bearings, a weak winding, a degraded ESC): rotor speed falls by sqrt(1-s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from monitor.errors import ConfigError

MAX_TIP_LOSS = 0.30
SPEED_GAIN = 0.17  # fractional speed-up per fraction of load torque lost
REBALANCE_RESIDUAL = 0.05
AERO_IMBALANCE = 0.1  # in-plane force per newton of thrust missing from one blade


@dataclass(frozen=True)
class FaultSpec:
    rotor: int  # ArduPilot motor number, 1-based
    kind: str = "tip_loss"  # "tip_loss" | "loe"
    severity: float = 0.0  # span fraction (tip_loss) or fraction of effectiveness lost (loe)
    onset_s: float = 0.0  # log time
    blades: str = "all"  # "one" | "all" (tip_loss only)

    def check(self, rotor_count: int) -> None:
        if not 1 <= self.rotor <= rotor_count:
            raise ConfigError(f"fault rotor: {self.rotor} not in 1..{rotor_count}")
        if self.kind == "tip_loss":
            if not 0.0 <= self.severity <= MAX_TIP_LOSS:
                raise ConfigError(f"fault severity: tip loss {self.severity} not in 0..0.30")
        elif self.kind == "loe":
            if not 0.0 <= self.severity < 1.0:
                raise ConfigError(
                    f"fault severity: loss of effectiveness {self.severity} not in 0..1"
                )
        else:
            raise ConfigError(f"fault kind: {self.kind!r}; choose tip_loss or loe")
        if self.blades not in ("one", "all"):
            raise ConfigError(f"fault blades: {self.blades!r}; choose one or all")
        if self.onset_s < 0.0:
            raise ConfigError(f"fault onset_s: {self.onset_s} is negative")

    def label(self) -> dict[str, object]:
        return {
            "rotor": self.rotor,
            "kind": self.kind,
            "severity": round(float(self.severity), 6),
            "onset_s": round(float(self.onset_s), 6),
            "blades": self.blades,
        }


@dataclass(frozen=True)
class RotorFactors:
    """What a fault does to one rotor, relative to healthy."""

    thrust: float = 1.0  # at a given rotor speed
    torque: float = 1.0  # at a given rotor speed
    speed: float = 1.0  # steady speed at a given command
    imbalance_kgm: float = 0.0  # added static imbalance (mass x radius)
    aero_imbalance: float = 0.0  # in-plane rotating force per newton of rotor thrust


class FaultModel(Protocol):
    def factors(
        self, fault: FaultSpec, blades: int, blade_mass_kg: float, radius_m: float
    ) -> RotorFactors: ...


class PhysicalFaults:
    """The default fault model (the docstring above)."""

    def factors(
        self, fault: FaultSpec, blades: int, blade_mass_kg: float, radius_m: float
    ) -> RotorFactors:
        s = float(fault.severity)
        if fault.kind == "loe":
            return RotorFactors(speed=(1.0 - s) ** 0.5)
        share = 1.0 / blades if fault.blades == "one" else 1.0
        thrust = 1.0 - share * (1.0 - (1.0 - s) ** 3)
        torque = 1.0 - share * (1.0 - (1.0 - s) ** 4)
        speed = 1.0 + SPEED_GAIN * (1.0 - torque)
        # tip mass s*m_blade at radius (1 - s/2) R
        imb = blade_mass_kg * s * (1.0 - 0.5 * s) * radius_m
        if fault.blades == "one":
            aero = AERO_IMBALANCE * (1.0 - (1.0 - s) ** 3) / blades
        else:
            imb *= REBALANCE_RESIDUAL
            aero = 0.0
        return RotorFactors(thrust, torque, speed, imb, aero)


def combine(a: RotorFactors, b: RotorFactors) -> RotorFactors:
    """Two faults on one rotor: factors multiply, imbalances add."""
    return RotorFactors(
        a.thrust * b.thrust,
        a.torque * b.torque,
        a.speed * b.speed,
        a.imbalance_kgm + b.imbalance_kgm,
        a.aero_imbalance + b.aero_imbalance,
    )
