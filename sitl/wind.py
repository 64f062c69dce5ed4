"""Wind: steady wind + Dryden turbulence + discrete 1-cos gusts, batched over flights.

Dryden low-altitude model (MIL-F-8785C, as in MATLAB's Dryden block): at height h (ft),
sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft). The frozen turbulence field is carried past
the vehicle by the mean wind (Taylor), at ``V = max(mean wind, 1 m/s)``. Each axis is the first-order
(Dryden u-type) shaping filter, discretised exactly: ``x' = a x + sigma sqrt(1 - a^2) n`` with
``a = exp(-V dt / L)``, so variance and correlation time do not depend on the step. Axes u, v, w are
along the mean wind, across it, and vertical (down). Gusts: ``A/2 (1 - cos(2 pi t/d))`` on
``t`` in [0, d], at Poisson times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from monitor.errors import ConfigError

FT = 0.3048


@dataclass(frozen=True)
class WindLevel:
    mean_mps: tuple[float, float]  # mean speed drawn uniformly in this range
    w20_mps: float  # wind speed at 20 ft that sets the turbulence intensity
    gust_mps: float  # 1-cos gust amplitude (peak)
    gust_rate_hz: float  # mean gusts per second
    gust_duration_s: tuple[float, float]


LEVELS: dict[str, WindLevel] = {
    "calm": WindLevel((0.0, 0.0), 0.0, 0.0, 0.0, (1.0, 1.0)),
    "light": WindLevel((1.0, 3.0), 4.0, 1.0, 1 / 20, (1.0, 4.0)),
    "moderate": WindLevel((3.0, 6.0), 8.0, 2.5, 1 / 15, (1.0, 4.0)),
    "strong": WindLevel((6.0, 9.0), 12.0, 4.0, 1 / 10, (1.0, 4.0)),
}

TURBULENCE_HEIGHT_M = 10.0
MAX_GUSTS = 24


def dryden_params(
    w20_mps: float, height_m: float = TURBULENCE_HEIGHT_M
) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_uvw m/s, L_uvw m) for the low-altitude Dryden model."""
    h = max(height_m / FT, 10.0)
    den = 0.177 + 0.000823 * h
    sw = 0.1 * w20_mps
    su = sw / den**0.4
    lw = h * FT
    lu = h / den**1.2 * FT
    return np.array([su, su, sw]), np.array([lu, lu, lw])


def check_level(level: str) -> WindLevel:
    try:
        return LEVELS[level]
    except KeyError:
        raise ConfigError(f"wind: {level!r}; choose {', '.join(LEVELS)}") from None


class WindField:
    """Wind velocity (NED, m/s) for F flights; ``step(dt, noise)`` advances it."""

    def __init__(self, levels: list[str], rngs: list[np.random.Generator], duration_s: float):
        f = len(levels)
        self.sigma = np.zeros((3, f))
        self.length_m = np.ones((3, f))
        self.mean_ned = np.zeros((3, f))
        self.axes = np.zeros((3, 3, f))  # (ned component, uvw axis, flight)
        self.speed = np.ones(f)
        self.gust_t0 = np.full((MAX_GUSTS, f), np.inf)
        self.gust_d = np.ones((MAX_GUSTS, f))
        self.gust_amp = np.zeros((3, MAX_GUSTS, f))
        for i, (name, rng) in enumerate(zip(levels, rngs, strict=True)):
            lv = check_level(name)
            spd = float(rng.uniform(*lv.mean_mps))
            direction = float(rng.uniform(0, 2 * math.pi))  # where the wind blows towards
            c, s = math.cos(direction), math.sin(direction)
            self.mean_ned[:, i] = (spd * c, spd * s, 0.0)
            self.axes[:, :, i] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
            self.speed[i] = max(spd, 1.0)
            sig, lm = dryden_params(lv.w20_mps)
            self.sigma[:, i] = sig
            self.length_m[:, i] = lm
            if lv.gust_rate_hz > 0:
                t, g = float(rng.exponential(1 / lv.gust_rate_hz)), 0
                while t < duration_s and g < MAX_GUSTS:
                    d = float(rng.uniform(*lv.gust_duration_s))
                    az = float(rng.uniform(0, 2 * math.pi))
                    amp = lv.gust_mps * float(rng.uniform(0.5, 1.0))
                    self.gust_t0[g, i], self.gust_d[g, i] = t, d
                    self.gust_amp[:, g, i] = (
                        amp * math.cos(az),
                        amp * math.sin(az),
                        0.1 * amp * float(rng.normal()),
                    )
                    t += d + float(rng.exponential(1 / lv.gust_rate_hz))
                    g += 1
        g = max(1, int(np.isfinite(self.gust_t0).sum(axis=0).max()))
        self.gust_t0, self.gust_d, self.gust_amp = (
            self.gust_t0[:g],
            self.gust_d[:g],
            self.gust_amp[:, :g],
        )
        self.turb_uvw = self.sigma * 0.0  # the first step starts each axis in its stationary law
        self._started = False
        self._dt = -1.0
        self._a = self._b = self.sigma
        self.wind_ned = self.mean_ned.copy()

    def step(self, t_s: float, dt: float, noise: np.ndarray) -> np.ndarray:
        """Advance by dt with standard normal ``noise`` (3, F); returns wind NED (3, F)."""
        if not self._started:
            self.turb_uvw = self.sigma * noise
            self._started = True
        else:
            if self._dt != dt:
                a = np.exp(-self.speed * dt / self.length_m)
                self._dt, self._a, self._b = dt, a, self.sigma * np.sqrt(1 - a * a)
            self.turb_uvw = self._a * self.turb_uvw + self._b * noise
        turb = np.einsum("cak,ak->ck", self.axes, self.turb_uvw)
        tau = t_s - self.gust_t0  # (G, F)
        on = (tau >= 0) & (tau <= self.gust_d)
        shape = np.where(
            on,
            0.5
            * (1 - np.cos((2 * math.pi * np.clip(tau, 0, None) / self.gust_d).astype(np.float32))),
            0.0,
        )
        gust = (self.gust_amp * shape[None]).sum(axis=1)
        self.wind_ned = self.mean_ned + turb + gust
        return self.wind_ned
