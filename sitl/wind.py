"""Wind: steady wind + Dryden turbulence + discrete 1-cos gusts, batched over flights.

Dryden low-altitude model (MIL-F-8785C, as in MATLAB's Dryden block): at height h (ft),
sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft). The frozen turbulence field is carried past
the vehicle by the mean wind (Taylor), at ``V = max(mean wind, 1 m/s)``. Shaping filters (the
Dryden forms, T = L/V): u: sigma sqrt(2T/pi) / (1 + T s); v and w: sigma sqrt(T/pi)
(1 + sqrt(3) T s) / (1 + T s)^2, realised as two first-order stages and discretised exactly
(transition matrix and process-noise covariance of the step), so variance and correlation do not
depend on the step: autocorrelation exp(-tau/T) (u) and (1 - tau/(2T)) exp(-tau/T) (v, w).
Axes u, v, w are along the mean wind, across it, and vertical (down). Gusts: ``A/2 (1 - cos(2 pi t/d))`` on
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
NOISE_DIMS = 5  # standard normals per step: u, then two for each of v and w
_SQRT3 = math.sqrt(3.0)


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
        self.turb_uvw = np.zeros_like(self.sigma)  # the first step starts in the stationary law
        self._x = np.zeros((2, 2, f))  # (state, axis v/w, F) of the second-order filters
        self._started = False
        self._dt = -1.0
        self.wind_ned = self.mean_ned.copy()

    def _discretise(self, dt: float) -> None:
        """Exact discrete transition and noise of each shaping filter for the step dt."""
        t_corr = self.length_m / self.speed  # (3, F) correlation time L/V
        a_u = np.exp(-dt / t_corr[0])
        self._au, self._bu = a_u, self.sigma[0] * np.sqrt(1 - a_u * a_u)
        a = 1.0 / t_corr[1:]  # (2, F)
        e = np.exp(-a * dt)
        self._phi = (e, a * dt * e)  # x1' = e x1; x2' = a dt e x1 + e x2
        e2 = e * e
        i0 = (1 - e2) / (2 * a)
        i1 = (1 - e2 * (1 + 2 * a * dt)) / (4 * a * a)
        i2 = (2 - e2 * (2 + 4 * a * dt + 4 * (a * dt) ** 2)) / (8 * a**3)
        q11, q12, q22 = a * a * i0, a**3 * i1, a**4 * i2  # unit-intensity white noise input
        l11 = np.sqrt(q11)
        l21 = q12 / l11
        self._chol = (l11, l21, np.sqrt(np.maximum(q22 - l21 * l21, 0.0)))
        self._scale = self.sigma[1:] / np.sqrt(a)  # the output variance of the unit filter is a
        self._a_pole = a
        self._dt = dt

    def step(self, t_s: float, dt: float, noise: np.ndarray) -> np.ndarray:
        """Advance by dt with standard normal ``noise`` (5, F); returns wind NED (3, F)."""
        if self._dt != dt:
            self._discretise(dt)
        x = self._x
        if not self._started:  # stationary start: x ~ N(0, P), P = a [[1/2, 1/4], [1/4, 1/4]]
            a = self._a_pole
            self.turb_uvw[0] = self.sigma[0] * noise[0]
            x[0] = np.sqrt(a / 2) * noise[1:3]
            x[1] = 0.5 * x[0] + np.sqrt(a / 8) * noise[3:5]
            self._started = True
        else:
            self.turb_uvw[0] = self._au * self.turb_uvw[0] + self._bu * noise[0]
            e, g = self._phi
            l11, l21, l22 = self._chol
            x1 = x[0]
            x[1] = g * x1 + e * x[1] + l21 * noise[1:3] + l22 * noise[3:5]
            x[0] = e * x1 + l11 * noise[1:3]
        self.turb_uvw[1:] = self._scale * (_SQRT3 * x[0] + (1 - _SQRT3) * x[1])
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
