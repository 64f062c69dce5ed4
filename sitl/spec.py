"""``FlightSpec``: what one simulated flight is, and the checks that refuse a bad one.

Frame, duration, mission, faults, wind level, seed, airframe (None: the frame's reference
airframe), physics and trace rates, controller gains, realism effects. ``check()`` raises ``ConfigError`` naming the
field. The rates must fit the simulator's grid, defined here and used by ``sitl.sim``: controllers
and mixer at ``CONTROL_HZ``, noise drawn in blocks of ``NOISE_BLOCK_S`` seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name
from sitl.airframe import MOTOR_ANGLES_DEG, AirframeParams, reference_airframe
from sitl.control import Gains
from sitl.effects import Effects
from sitl.faults import FaultSpec
from sitl.wind import check_level

CONTROL_HZ = 400
NOISE_BLOCK_S = 1


@dataclass(frozen=True)
class FlightSpec:
    frame: str = "hexa-x"
    duration_s: float = 30.0
    mission: str = "hover"  # hover | paper | trajectory | random
    faults: tuple[FaultSpec, ...] = ()
    wind: str = "calm"  # calm | light | moderate | strong
    seed: int = 0
    airframe: AirframeParams | None = None  # None: the reference airframe for the frame
    cg_spread_m: float | None = None  # per-flight horizontal CG spread; None: the default 2 mm
    physics_hz: int = 400
    trace_hz: int = 100
    gains: Gains = field(default_factory=Gains)
    effects: Effects = field(default_factory=Effects)  # realism effects (sitl.effects), all on

    def check(self) -> None:
        if self.frame not in MOTOR_ANGLES_DEG:
            raise ConfigError(f"frame: {self.frame!r}; choose {', '.join(MOTOR_ANGLES_DEG)}")
        if not 0 < self.duration_s <= 7200:
            raise ConfigError(f"duration_s: {self.duration_s} not in (0, 7200]")
        if self.physics_hz % CONTROL_HZ or self.physics_hz <= 0:
            raise ConfigError(f"physics_hz: {self.physics_hz} is not a multiple of {CONTROL_HZ}")
        if (
            self.trace_hz <= 0
            or self.physics_hz % self.trace_hz
            or self.trace_hz * NOISE_BLOCK_S % 1
        ):
            raise ConfigError(
                f"trace_hz: {self.trace_hz} does not divide physics_hz {self.physics_hz}"
            )
        check_level(self.wind)
        if self.cg_spread_m is not None and not 0.0 <= self.cg_spread_m <= 0.05:
            raise ConfigError(f"cg_spread_m: {self.cg_spread_m} not in [0, 0.05]")
        af = self.airframe_params()
        n = frame_by_name(self.frame).rotor_count
        if af.rotor_count != n or af.frame != self.frame:
            raise ConfigError(f"airframe: {af.id} is a {af.frame}, the flight a {self.frame}")
        for fs in self.faults:
            fs.check(n)

    def airframe_params(self) -> AirframeParams:
        return self.airframe if self.airframe is not None else reference_airframe(self.frame)
