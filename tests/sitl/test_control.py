"""ArduCopter control: the mixer and thrust linearisation, and closed-loop step responses."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from monitor.pipeline.frames import frame_by_name
from sitl.control import (
    SPIN_MIN_SPEED,
    Gains,
    HarmonicNotch,
    Mixer,
    lift_max,
    ratio_to_speed,
    thrust_to_ratio,
)
from sitl.effects import Effects
from sitl.sim import Simulator
from sitl.spec import FlightSpec

CLEAN = Effects.none()  # the physics without the realism effects

G = Gains()


def _mixer(frame: str = "hexa-x") -> Mixer:
    m = frame_by_name(frame).motors
    return Mixer(
        np.array([x.roll for x in m]),
        np.array([x.pitch for x in m]),
        np.array([x.yaw for x in m]),
        G,
    )


def _mix(
    mx: Mixer, roll: float, pitch: float, yaw: float, thr: float, v: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    a = [np.array([x]) for x in (roll, pitch, yaw, thr)]
    return mx.mix(a[0], a[1], a[2], a[3], np.maximum(a[3], 0.5 * a[3] + 0.5 * 0.3), np.array([v]))


def test_mixer_is_linear_inside_its_limits() -> None:
    mx = _mixer()
    thrust, _ = _mix(mx, 0.05, -0.03, 0.02, 0.4)
    expect = 0.4 + 0.05 * mx.rf[:, 0] - 0.03 * mx.pf[:, 0] + 0.02 * mx.yf[:, 0]
    np.testing.assert_allclose(thrust[:, 0], expect, atol=1e-12)


def test_mixer_keeps_outputs_in_range_and_gives_roll_priority_over_yaw() -> None:
    mx = _mixer()
    thrust, ratio = _mix(mx, 0.9, 0.0, 0.9, 0.5)
    assert thrust.min() >= -1e-12 and thrust.max() <= 1 + 1e-12
    assert 0.0 <= ratio.min() and ratio.max() <= 1.0
    rf, yf = mx.rf[:, 0], mx.yf[:, 0]
    plain, _ = _mix(mx, 0.9, 0.0, 0.0, 0.5)
    assert rf @ thrust[:, 0] >= 0.8 * (rf @ plain[:, 0])  # roll mostly kept
    assert yf @ thrust[:, 0] <= 0.3 * 0.9 * (yf @ yf)  # yaw cut back to the headroom left
    assert yf @ thrust[:, 0] >= 0.5 * G.yaw_headroom * 0.001 * (yf @ yf)  # but not below it
    # a full yaw demand alone is limited by the headroom, never drives a motor out of range
    thrust, _ = _mix(mx, 0.0, 0.0, 1.0, 0.1)
    assert thrust.min() >= 0.0


@pytest.mark.parametrize("volts", [1.0, 0.9, 0.8])
def test_thrust_linearisation_inverts_the_motor_curve_at_any_battery_voltage(volts: float) -> None:
    t = np.linspace(0.05, 0.8, 12)[:, None]  # mixer thrust, (R, 1)
    lm = lift_max(np.array([volts]), G.thst_expo)
    ratio = thrust_to_ratio(t * (1 / lm), lm, G.thst_expo) / volts  # as Mixer.mix does
    v = np.array([volts])
    om = ratio_to_speed(ratio, v, np.ones_like(t) * 890.0, np.array([True]), np.array([True]), G)
    thrust_fraction = (om / 890.0) ** 2  # plant thrust over its maximum at full voltage
    np.testing.assert_allclose(thrust_fraction, t, rtol=1e-9)


def test_the_idle_effect_keeps_a_motor_at_spin_min_turning_and_leaves_the_curve_above() -> None:
    """At MOT_SPIN_MIN the curve alone gives zero speed; with the idle effect the ESC's idle speed
    (a quarter of full at full voltage, scaled by it, rising with the output), above the ground
    idle at MOT_SPIN_ARM; where the curve gives more, the curve."""
    ratio = np.array([[0.0], [0.02], [0.5], [1.0]])
    v, top = np.array([0.9]), np.full((4, 1), 890.0)
    yes, no = np.array([True]), np.array([False])
    bare = ratio_to_speed(ratio, v, top, yes, yes, G)
    idle = ratio_to_speed(ratio, v, top, yes, yes, G, idle=True)
    ground = ratio_to_speed(ratio, v, top, yes, no, G, idle=True)
    assert bare[0, 0] == 0.0
    np.testing.assert_allclose(idle[0, 0], SPIN_MIN_SPEED * 0.9 * 890.0)
    assert idle[0, 0] < idle[1, 0] < 0.3 * 890.0 and idle[1, 0] > bare[1, 0]  # rises with it
    np.testing.assert_array_equal(idle[2:], bare[2:])
    assert 0.0 < ground[0, 0] < idle[0, 0]
    np.testing.assert_array_equal(ground, ratio_to_speed(ratio, v, top, yes, no, G))


@pytest.fixture
def hovering() -> Simulator:
    sim = Simulator([FlightSpec(effects=CLEAN, duration_s=30.0, mission="hover", seed=21)])
    sim.step(int(7.0 * sim.physics_hz))
    return sim


def _angle_step(sim: Simulator, axis: int, step_rad: float, seconds: float) -> np.ndarray:
    start = float(sim.snapshot()["euler_rad"][0, axis])
    target = start + step_rad
    out = []
    for _ in range(int(seconds * sim.physics_hz)):
        sim.ctrl.cmd_euler[axis] = target
        sim.step(1)
        out.append(sim.snapshot()["euler_rad"][0, axis] - start)
    return np.unwrap(np.array(out)) / step_rad


@pytest.mark.parametrize(("axis", "deg"), [(0, 10.0), (1, -10.0), (2, 30.0)])
def test_attitude_step_response_is_stable_with_bounded_overshoot(
    hovering: Simulator, axis: int, deg: float
) -> None:
    y = _angle_step(hovering, axis, math.radians(deg), 2.0)
    hz = hovering.physics_hz
    rise_s = np.argmax(y >= 0.9) / hz
    assert 0.0 < rise_s < (1.0 if axis == 2 else 0.5)
    assert y.max() < 1.15  # overshoot below 15 %
    # yaw is slower (a small I gain unwinds what the slew built up), as on a real vehicle
    assert np.abs(y[int(1.5 * hz) :] - 1.0).max() < (0.10 if axis == 2 else 0.05)


def test_velocity_step_response_is_stable_with_bounded_overshoot(hovering: Simulator) -> None:
    sim = hovering
    alt = float(sim.mission.reference(sim.t_s)[0][2, 0])
    t0, accel = sim.t_s, 2.5  # a velocity step shaped by WPNAV_ACCEL, as AC_PosControl shapes it

    def reference(t_s: float) -> tuple[np.ndarray, ...]:
        pos = sim.ekf_pos[0].copy()
        pos[2] = alt
        ramp = (t_s - t0) * accel < 2.0
        vel = np.array([[min(2.0, (t_s - t0) * accel)], [0.0], [0.0]])
        acc = np.array([[accel if ramp else 0.0], [0.0], [0.0]])
        return pos, vel, acc, np.array([sim.ctrl.cmd_euler[2, 0]])

    sim.reference_override = reference
    vn = []
    for _ in range(int(6.0 * SAMPLE_HZ)):
        sim.step(sim.physics_hz // SAMPLE_HZ)
        vn.append(sim.snapshot()["vel_ned_mps"][0])
    v = np.array(vn)
    y = v[:, 0] / 2.0
    assert np.argmax(y >= 0.9) / SAMPLE_HZ < 2.0
    assert y.max() < 1.15
    assert np.abs(y[int(3.0 * SAMPLE_HZ) :] - 1.0).max() < 0.1
    assert np.abs(v[:, 1]).max() < 0.3 and np.abs(v[:, 2]).max() < 0.3


SAMPLE_HZ = 50


def test_the_harmonic_notch_takes_out_its_centre_and_passes_the_rest() -> None:
    """INS_HNTCH_*: 40 dB deep at its centre, the rate loop's band (a tenth of it) untouched."""
    dt = 1.0 / 400.0
    t = np.arange(4000) * dt
    notch = HarmonicNotch(2, Gains(hntch_enable=True))
    notch.set_center(np.array([150.0, 120.0]), dt)
    out = []
    for k in range(len(t)):
        x = np.sin(2 * np.pi * np.array([150.0, 15.0]) * t[k])
        out.append(notch.apply(np.tile(x, (3, 1))))
    y = np.array(out)[2000:, 0]  # (T, flights) of axis 0, after the transient
    assert np.sqrt(np.mean(y[:, 0] ** 2)) < 0.05 * np.sqrt(0.5)  # at the centre: below -26 dB
    assert abs(np.sqrt(np.mean(y[:, 1] ** 2)) / np.sqrt(0.5) - 1) < 0.05  # 15 Hz passes


def test_the_notch_follows_the_blade_pass_frequency_and_is_logged() -> None:
    spec = FlightSpec(frame="quad-x", mission="hover", duration_s=8.0, seed=1)
    on = Simulator([replace(spec, gains=Gains(hntch_enable=True))])
    on.step(on.physics_hz * 6)
    blade_hz = on.state.omega.mean(axis=0) * 2 / (2 * np.pi)
    np.testing.assert_allclose(on.ctrl.notch.center_hz, np.maximum(blade_hz, 80.0), rtol=0.02)
    assert on.params(0)["INS_HNTCH_ENABLE"] == 1.0
    off = Simulator([spec])
    assert off.ctrl.notch is None and off.params(0).get("INS_HNTCH_ENABLE", 0.0) == 0.0
