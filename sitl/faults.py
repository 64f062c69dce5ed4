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
(worn bearings, a weak winding, a degraded ESC; the propeller unchanged): rotor speed falls by
sqrt(1-s).

Motor and ESC failures (``MOTOR_KINDS``, severity 1: the rotor no longer does what it is told),
applied by ``MotorFaults`` to the speed the ESC drives towards and to the logged output:

* ``dead``: no thrust whatever the command (a dead motor or ESC): the rotor spins down with its
  motor time constant; the autopilot's output to it goes on (and rises, as the loop asks for more).
* ``forced``: the output is taken from the autopilot and held at ``pwm_us`` (RCOU shows it), as the
  ArduPilot SITL motor-loss logs do; the rotor follows that output (1000 us: stopped).
* ``stuck``: the rotor speed is frozen at its value at the onset, whatever the command.
* ``intermittent``: ESC desync bursts: the motor stalls for 50-500 ms, restarts, runs
  for 0.3-2 s, stalls again (drawn from the fault's own seed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from monitor.errors import ConfigError

MAX_TIP_LOSS = 0.30
SPEED_GAIN = 0.17  # fractional speed-up per fraction of load torque lost
REBALANCE_RESIDUAL = 0.05
AERO_IMBALANCE = 0.1  # in-plane force per newton of thrust missing from one blade
MOTOR_KINDS = ("dead", "forced", "stuck", "intermittent")
KINDS = ("tip_loss", "loe", *MOTOR_KINDS)
BURST_S = (0.05, 0.5)  # intermittent: stall length, uniform
RUN_S = (0.3, 2.0)  # intermittent: running time between stalls, uniform


@dataclass(frozen=True)
class FaultSpec:
    rotor: int  # ArduPilot motor number, 1-based
    kind: str = "tip_loss"  # "tip_loss" | "loe"
    severity: float = 0.0  # span fraction (tip_loss) or fraction of effectiveness lost (loe)
    onset_s: float = 0.0  # log time
    blades: str = "all"  # "one" | "all" (tip_loss only)
    pwm_us: float = 1000.0  # forced only: the output held

    def check(self, rotor_count: int) -> None:
        if not 1 <= self.rotor <= rotor_count:
            raise ConfigError(f"fault rotor: {self.rotor} not in 1..{rotor_count}")
        if self.kind in MOTOR_KINDS:
            if self.severity != 1.0:
                raise ConfigError(f"fault severity: a {self.kind} motor has severity 1")
            if not 800.0 <= self.pwm_us <= 2200.0:
                raise ConfigError(f"fault pwm_us: {self.pwm_us} not in 800..2200")
        elif self.kind == "tip_loss":
            if not 0.0 <= self.severity <= MAX_TIP_LOSS:
                raise ConfigError(f"fault severity: tip loss {self.severity} not in 0..0.30")
        elif self.kind == "loe":
            if not 0.0 <= self.severity < 1.0:
                raise ConfigError(
                    f"fault severity: loss of effectiveness {self.severity} not in 0..1"
                )
        else:
            raise ConfigError(f"fault kind: {self.kind!r}; choose {', '.join(KINDS)}")
        if self.blades not in ("one", "all"):
            raise ConfigError(f"fault blades: {self.blades!r}; choose one or all")
        if self.onset_s < 0.0:
            raise ConfigError(f"fault onset_s: {self.onset_s} is negative")

    def label(self) -> dict[str, object]:
        out: dict[str, object] = {
            "rotor": self.rotor,
            "kind": self.kind,
            "severity": round(float(self.severity), 6),
            "onset_s": round(float(self.onset_s), 6),
        }
        if self.kind == "forced":
            out["pwm_us"] = round(float(self.pwm_us), 3)
        elif self.kind not in MOTOR_KINDS:
            out["blades"] = self.blades
        return out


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
        if fault.kind in MOTOR_KINDS:
            return RotorFactors()  # applied to the motor's drive by MotorFaults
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


NONE, DEAD, FORCED, STUCK, INTERMITTENT = 0, 1, 2, 3, 4
_MODE = {"dead": DEAD, "forced": FORCED, "stuck": STUCK, "intermittent": INTERMITTENT}


class MotorFaults:
    """Motor and ESC failures of F flights (module docstring), as overrides of the (R, F) speed the
    ESCs drive towards and of the logged outputs. ``speed_of_output(pwm_us, rotor, flight)``
    gives the steady speed an output holds (the controller's curve)."""

    def __init__(self, rotors: int, flights: int) -> None:
        self.mode = np.zeros((rotors, flights), np.int8)
        self.speed_radps = np.zeros((rotors, flights))  # stuck / forced: the speed held
        self.pwm_us = np.zeros((rotors, flights))  # forced: the output held
        self.active = False
        # intermittent: (rotor, flight) -> [stall start, stall end, generator]
        self._bursts: dict[tuple[int, int], list[object]] = {}
        self._stalled = np.zeros((rotors, flights), bool)

    def start(
        self,
        flight: int,
        fault: FaultSpec,
        t_s: float,
        omega_now: float,
        forced_speed: float,
        seed: int,
    ) -> None:
        j = fault.rotor - 1
        self.mode[j, flight] = _MODE[fault.kind]
        if fault.kind == "stuck":
            self.speed_radps[j, flight] = omega_now
        elif fault.kind == "forced":
            self.speed_radps[j, flight] = forced_speed
            self.pwm_us[j, flight] = fault.pwm_us
        elif fault.kind == "intermittent":
            rng = np.random.default_rng([seed, fault.rotor, int(round(fault.onset_s * 1000)), 0x1E])
            start = t_s + float(rng.uniform(*RUN_S)) * 0.25  # the first stall soon after onset
            self._bursts[(j, flight)] = [start, start + float(rng.uniform(*BURST_S)), rng]
        self.active = True

    def apply(self, t_s: float, omega_ss: np.ndarray) -> None:
        """Override the ESCs' target speeds (R, F) in place."""
        if not self.active:
            return
        m = self.mode
        omega_ss[m == DEAD] = 0.0
        held = (m == STUCK) | (m == FORCED)
        omega_ss[held] = self.speed_radps[held]
        for (j, i), b in self._bursts.items():
            while t_s >= b[1]:  # past this stall: draw the next
                rng = b[2]
                assert isinstance(rng, np.random.Generator)
                b[0] = float(b[1]) + float(rng.uniform(*RUN_S))  # type: ignore[arg-type]
                b[1] = float(b[0]) + float(rng.uniform(*BURST_S))  # type: ignore[arg-type]
            stalled = t_s >= b[0]  # type: ignore[operator]
            self._stalled[j, i] = stalled
            if stalled:
                omega_ss[j, i] = 0.0

    def outputs(self, pwm_us: np.ndarray) -> np.ndarray:
        """The logged outputs (R, F): a forced output shows the value it is held at."""
        if not self.active:
            return pwm_us
        forced = self.mode == FORCED
        if not forced.any():
            return pwm_us
        return np.where(forced, self.pwm_us, pwm_us)
