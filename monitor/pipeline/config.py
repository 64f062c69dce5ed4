"""How logs become states and windows: the pipeline's one config, checked on construction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from monitor.validate import choice, integer, number, positive

__all__ = ["PipelineConfig"]


@dataclass(frozen=True)
class PipelineConfig:
    """How logs become states and windows. Checked on construction; errors name the field."""

    rate_hz: float = 10.0  # reference grid rate
    window: int = 100  # states per window
    stride: int = 1  # states between consecutive batch windows
    max_gap_s: float = 1.0  # a longer gap in any required stream splits the timeline
    spin_pwm_us: float = 1250.0  # mean motor output above this: rotors turning (in flight)
    spin_rpm: float = 2000.0  # mean ESC rpm above this: rotors turning (in flight)
    rotor_channel: Literal["auto", "rpm", "pwm"] = "auto"  # auto: rpm where present, else pwm

    def __post_init__(self) -> None:
        positive(self, "pipeline", "rate_hz", "max_gap_s")
        number(self, "pipeline", "spin_pwm_us", "spin_rpm", lo=0.0)
        integer(self, "pipeline", "window", lo=2)
        integer(self, "pipeline", "stride", lo=1)
        choice(self, "pipeline", "rotor_channel", ("auto", "rpm", "pwm"))
