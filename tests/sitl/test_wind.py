"""Wind: Dryden turbulence statistics match their parameters at any step; gusts; levels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monitor.errors import ConfigError
from sitl.effects import Effects
from sitl.sim import Simulator
from sitl.spec import FlightSpec
from sitl.wind import FT, LEVELS, NOISE_DIMS, WindField, dryden_params

CLEAN = Effects.none()  # the physics without the realism effects

FLIGHTS = 40
DURATION_S = 400.0


def test_dryden_parameters_follow_mil_f_8785c() -> None:
    sigma, length = dryden_params(8.0, height_m=10.0)
    h = 10.0 / FT
    assert sigma[2] == pytest.approx(0.8)
    assert sigma[0] == pytest.approx(0.8 / (0.177 + 0.000823 * h) ** 0.4)
    assert length[2] == pytest.approx(10.0)
    assert length[0] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * FT)
    assert sigma[0] == sigma[1] and length[0] == length[1]


def _turbulence(dt: float) -> tuple[WindField, np.ndarray]:
    rngs = [np.random.default_rng([9, i]) for i in range(FLIGHTS)]
    wf = WindField(["moderate"] * FLIGHTS, rngs, DURATION_S)
    wf.gust_amp[:] = 0.0  # turbulence alone
    noise = np.random.default_rng(1)
    n = int(DURATION_S / dt)
    out = np.empty((n, 3, FLIGHTS))
    for k in range(n):
        wf.step(k * dt, dt, noise.standard_normal((NOISE_DIMS, FLIGHTS)))
        out[k] = wf.turb_uvw
    return wf, out


@pytest.mark.parametrize("dt", [0.01, 0.04])
def test_turbulence_variance_and_correlation_time_match_the_dryden_parameters(dt: float) -> None:
    wf, x = _turbulence(dt)
    tcorr = wf.length_m / wf.speed  # (3, F) correlation time T = L/V of each axis and flight
    z = x / wf.sigma[None]  # unit variance if the scaling is right
    assert np.var(z[:, 0]) == pytest.approx(1.0, rel=0.15)  # long correlation: fewer samples
    assert np.var(z[:, 1]) == pytest.approx(1.0, rel=0.15)
    assert np.var(z[:, 2]) == pytest.approx(1.0, rel=0.05)

    def rho(axis: int, lag_t: float) -> float:
        lags = np.round(lag_t * tcorr[axis] / dt).astype(int)
        return float(
            np.mean(
                [np.mean(z[: -lags[i], axis, i] * z[lags[i] :, axis, i]) for i in range(FLIGHTS)]
            )
        )

    # Dryden: u exp(-tau/T); v, w (1 - tau/(2T)) exp(-tau/T)
    assert rho(2, 1.0) == pytest.approx(0.5 * math.exp(-1.0), abs=0.04)
    assert rho(2, 2.0) == pytest.approx(0.0, abs=0.04)
    assert rho(2, 0.5) == pytest.approx(0.75 * math.exp(-0.5), abs=0.04)
    assert rho(0, 0.1) == pytest.approx(math.exp(-0.1), abs=0.05)


def test_gust_is_a_one_minus_cosine_of_the_configured_peak() -> None:
    wf = WindField(["strong"], [np.random.default_rng(3)], 60.0)
    wf.sigma[:] = 0.0
    t0, d = float(wf.gust_t0[0, 0]), float(wf.gust_d[0, 0])
    amp = np.linalg.norm(wf.gust_amp[:, 0, 0])
    zero = np.zeros((NOISE_DIMS, 1))
    assert np.linalg.norm(
        wf.step(t0 - 0.01, 0.01, zero)[:, 0] - wf.mean_ned[:, 0]
    ) == pytest.approx(0.0, abs=1e-9)
    peak = np.linalg.norm(wf.step(t0 + d / 2, 0.01, zero)[:, 0] - wf.mean_ned[:, 0])
    assert peak == pytest.approx(amp, rel=1e-6)
    assert 0.5 * LEVELS["strong"].gust_mps <= amp <= 1.05 * LEVELS["strong"].gust_mps


def test_levels_grow_from_calm_to_strong_and_unknown_levels_are_refused() -> None:
    rng = [np.random.default_rng(1) for _ in range(4)]
    wf = WindField(["calm", "light", "moderate", "strong"], rng, 30.0)
    speed = np.linalg.norm(wf.mean_ned, axis=0)
    assert speed[0] == 0.0 and np.all(np.diff(speed) > 0)
    assert wf.sigma[:, 0].max() == 0.0 and np.all(np.diff(wf.sigma[0]) > 0)
    calm = wf.step(5.0, 0.01, np.ones((NOISE_DIMS, 4)))
    assert np.all(calm[:, 0] == 0.0)
    with pytest.raises(ConfigError, match="wind"):
        WindField(["gale"], [np.random.default_rng(1)], 10.0)


@pytest.mark.parametrize("level", ["light", "moderate", "strong"])
def test_each_level_draws_its_documented_wind(level: str) -> None:
    lv = LEVELS[level]
    n = 200
    wf = WindField([level] * n, [np.random.default_rng(s) for s in range(n)], 120.0)
    speed = np.linalg.norm(wf.mean_ned, axis=0)
    lo, hi = lv.mean_mps
    assert speed.min() >= lo and speed.max() <= hi and np.ptp(speed) > 0.8 * (hi - lo)
    assert np.all(wf.mean_ned[2] == 0.0)  # horizontal mean wind, from all directions
    heading = np.arctan2(wf.mean_ned[1], wf.mean_ned[0])
    assert np.histogram(heading, bins=4, range=(-math.pi, math.pi))[0].min() > n / 8
    sigma, _ = dryden_params(lv.w20_mps)
    np.testing.assert_allclose(wf.sigma, np.broadcast_to(np.asarray(sigma)[:, None], (3, n)))
    gusts = np.isfinite(wf.gust_t0).sum(axis=0)  # Poisson count over 120 s
    assert gusts.mean() == pytest.approx(120.0 * lv.gust_rate_hz, rel=0.35)
    amp = np.linalg.norm(wf.gust_amp[:2], axis=0)[np.isfinite(wf.gust_t0)]  # horizontal peak
    assert amp.min() >= 0.5 * lv.gust_mps - 1e-9 and amp.max() <= lv.gust_mps + 1e-9


def test_strong_wind_flight_stays_on_track() -> None:
    sim = Simulator(
        [FlightSpec(effects=CLEAN, duration_s=16.0, mission="paper", wind="strong", seed=4)], True
    )
    sim.step(int(16.0 * sim.physics_hz))
    (tr,) = sim.traces()
    rows = np.flatnonzero(tr.t_s >= 4.0)[::10]
    ref = np.stack([sim.mission.reference(float(tr.t_s[k]))[0][:, 0] for k in rows])
    assert np.linalg.norm(tr.pos_ned_m[rows] - ref, axis=1).max() < 1.5
    assert np.linalg.norm(tr.label["flight"]["wind_mean_ned_mps"]) >= 6.0
