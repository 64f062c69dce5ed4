"""Sensors and estimator: ESC RPM quantisation, battery sag, the EKF cores' error processes, and a
blade imbalance that rotates at its rotor's speed in the IMU and VIBE."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.effects import Effects
from sitl.faults import FaultSpec
from sitl.sensors import EKF_CORES, EKF_ERRORS, ESC_RPM_NOISE, POLE_PAIRS, Ekf, esc_rpm
from sitl.sim import Simulator
from sitl.spec import FlightSpec
from sitl.trace import FlightTrace

CLEAN = Effects.none()  # the physics without the realism effects

RPM_STEP = 100.0 / POLE_PAIRS


def test_esc_rpm_is_quantised_with_its_noise_and_zero_when_stopped() -> None:
    rng = np.random.default_rng(0)
    rpm = np.full(20_000, 5_000.0)
    meas = esc_rpm(rpm, rng.standard_normal(rpm.size), np.ones(rpm.size, bool))
    steps = meas / RPM_STEP
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.unique(meas).size >= 5  # the noise spreads it over several steps
    expected = math.hypot(ESC_RPM_NOISE * 5_000.0, RPM_STEP / math.sqrt(12))
    assert meas.std() == pytest.approx(expected, rel=0.05)
    assert meas.mean() == pytest.approx(5_000.0, abs=1.0)
    assert not esc_rpm(rpm[:3], np.zeros(3), np.zeros(3, bool)).any()


def test_ekf_cores_carry_gauss_markov_errors_of_the_configured_sigma_and_time() -> None:
    f, hz = 4000, 100.0
    rng = np.random.default_rng(1)
    ekf = Ekf(f, np.ones(f), hz, rng.standard_normal((EKF_CORES, 12, f)))
    start = ekf.state.astype(np.float64).copy()
    lag_s = 3.0
    for _ in range(int(lag_s * hz)):
        ekf.step(rng.standard_normal((EKF_CORES, 12, f)).astype(np.float32))
    end = ekf.state.astype(np.float64)
    order = ["pos_ne", "pos_ne", "pos_d", *["vel"] * 3, "tilt", "tilt", "yaw", *["gbias"] * 3]
    for k, name in enumerate(order):
        sigma, tau = EKF_ERRORS[name]
        for c in range(EKF_CORES):
            assert end[c, k].std() == pytest.approx(sigma, rel=0.06), name  # stationary
            corr = np.corrcoef(start[c, k], end[c, k])[0, 1]
            assert corr == pytest.approx(math.exp(-lag_s / tau), abs=0.04), name
        # the cores' errors are independent of each other (documented limit)
        assert abs(np.corrcoef(end[0, k], end[1, k])[0, 1]) < 0.06, name
    # what the outputs carry is the error smoothed by 0.5 s: it follows the process closely
    err = ekf.err.astype(np.float64)
    assert np.corrcoef(err[0, 3], end[0, 3])[0, 1] > 0.9


@pytest.fixture(scope="module")
def imbalance() -> tuple[FlightTrace, FlightTrace]:
    """A healthy hover and one with 15 % off one blade of rotor 2, IMU rows at the physics rate."""
    specs = [
        FlightSpec(effects=CLEAN, duration_s=8.0, mission="hover", seed=21, trace_hz=400),
        FlightSpec(
            effects=CLEAN,
            duration_s=8.0,
            mission="hover",
            seed=21,
            trace_hz=400,
            faults=(FaultSpec(2, "tip_loss", 0.15, blades="one"),),
        ),
    ]
    sim = Simulator(specs, record=True)
    sim.step(int(8.0 * sim.physics_hz))
    healthy, cut = sim.traces()
    return healthy, cut


def _spectrum(tr: FlightTrace, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = tr.accel_body_mps2[sel, :2]
    a = (a - a.mean(axis=0)) * np.hanning(a.shape[0])[:, None]
    power = (np.abs(np.fft.rfft(a, axis=0)) ** 2).sum(axis=1)  # in-plane x and y
    return np.fft.rfftfreq(a.shape[0], 1.0 / tr.rate_hz), power


def test_one_blade_imbalance_rotates_at_the_damaged_rotor_speed(
    imbalance: tuple[FlightTrace, FlightTrace],
) -> None:
    healthy, cut = imbalance
    sel = cut.t_s >= 4.0
    hz = cut.rotor_rpm[sel] / 60.0  # (n, rotors)
    lo, hi = hz[:, 1].min() - 0.5, hz[:, 1].max() + 0.5
    freq, power = _spectrum(cut, sel)
    peak = freq[5:][np.argmax(power[5:])]
    assert lo <= peak <= hi, (peak, lo, hi)
    assert peak > np.delete(hz, 1, axis=1).max()  # the damaged rotor spins fastest
    band = (freq >= lo) & (freq <= hi)
    assert power[band].sum() > 0.8 * power.sum()  # most in-plane vibration is that rotor's
    _, power_h = _spectrum(healthy, healthy.t_s >= 4.0)
    assert power[band].sum() > 100 * power_h[band].sum()
    vibe = [np.linalg.norm(t.vibe_mps2[t.t_s >= 4.0], axis=1).mean() for t in (healthy, cut)]
    assert vibe[1] > 3.0 * vibe[0]
    steps = cut.esc_rpm[cut.esc_rpm > 0] / RPM_STEP  # the trace's ESC rows are quantised too
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)


def test_battery_sags_on_its_internal_resistance() -> None:
    sim = Simulator(
        [FlightSpec(effects=CLEAN, duration_s=20.0, mission="paper", seed=8)], record=True
    )
    sim.step(int(20.0 * sim.physics_hz))
    (tr,) = sim.traces()
    air = tr.t_s >= 3.0
    amps, volts = tr.battery_a[air], tr.battery_v[air]
    assert amps.max() - amps.min() > 5.0  # climb, cruise and descent load it differently
    fit = np.linalg.lstsq(np.stack([np.ones_like(amps), amps], axis=1), volts, rcond=None)[0]
    r_ohm = sim.vehicle.batt_r[0]
    assert -fit[1] == pytest.approx(r_ohm, rel=0.15)  # dV/dI = -R
    assert tr.battery_v[air].max() < tr.battery_v[tr.t_s < 0.9].min()  # under load, below rest
