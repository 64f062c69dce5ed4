"""How logs become states and windows: the pipeline's one config, checked on construction."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal

from monitor.errors import ConfigError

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
        def bad(name: str, why: str) -> ConfigError:
            return ConfigError(f"pipeline.{name}: {why} (got {getattr(self, name)!r})")

        for name in ("rate_hz", "max_gap_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise bad(name, "must be a number")
            if not math.isfinite(value) or value <= 0:
                raise bad(name, "must be a finite number > 0")
            object.__setattr__(self, name, float(value))  # plain floats (numpy scalars too)
        for name in ("spin_pwm_us", "spin_rpm"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise bad(name, "must be a number")
            if not math.isfinite(value) or value < 0:
                raise bad(name, "must be a finite number >= 0")
            object.__setattr__(self, name, float(value))
        for name, low in (("window", 2), ("stride", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise bad(name, "must be an integer")
            if value < low:
                raise bad(name, f"must be >= {low}")
            object.__setattr__(self, name, int(value))
        if self.rotor_channel not in ("auto", "rpm", "pwm"):
            raise bad("rotor_channel", "must be 'auto', 'rpm' or 'pwm'")
