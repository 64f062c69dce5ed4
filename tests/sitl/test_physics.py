"""The physics must be shown: hover solution, step-size independence, determinism, ground phases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name
from sitl.airframe import MOTOR_ANGLES_DEG, draw_airframes, reference_airframe
from sitl.effects import Effects
from sitl.sim import Simulator, simulate
from sitl.spec import FlightSpec

CLEAN = Effects.none()  # the physics without the realism effects


@pytest.mark.parametrize("frame", sorted(MOTOR_ANGLES_DEG))
def test_motor_geometry_gives_arducopter_mixer_factors(frame: str) -> None:
    a = np.radians(MOTOR_ANGLES_DEG[frame])
    roll, pitch = np.cos(a + math.pi / 2), np.cos(a)
    roll, pitch = 0.5 * roll / np.abs(roll).max(), 0.5 * pitch / np.abs(pitch).max()
    motors = frame_by_name(frame).motors
    np.testing.assert_allclose(roll, [m.roll for m in motors], atol=1e-9)
    np.testing.assert_allclose(pitch, [m.pitch for m in motors], atol=1e-9)


@pytest.fixture(scope="module")
def hover() -> tuple[Simulator, object]:
    sim = Simulator(
        [FlightSpec(effects=CLEAN, duration_s=16.0, mission="hover", seed=3)], record=True
    )
    sim.step(int(16.0 * sim.physics_hz))
    return sim, sim.traces()[0]


def test_hover_matches_the_analytic_hover_solution(hover: tuple[Simulator, object]) -> None:
    sim, tr = hover
    steady = tr.t_s >= 10.0
    trim = sim.hover_trim(0)
    rpm = tr.esc_rpm[steady].mean(axis=0)
    np.testing.assert_allclose(rpm, trim["rpm"], rtol=0.01)
    np.testing.assert_allclose(tr.pwm_us[steady].mean(axis=0), trim["pwm_us"], atol=3.0)
    assert tr.rate_out[steady, 3].mean() == pytest.approx(trim["mixer_in"][0], rel=0.02)
    # the rotors differ (CG shift, motor spread), and the simulation shows the same pattern
    assert np.argmax(rpm) == np.argmax(trim["rpm"])


def test_hover_holds_position_within_0_3_m_in_calm_air(hover: tuple[Simulator, object]) -> None:
    sim, tr = hover
    target = sim.mission.reference(15.0)[0][:, 0]
    airborne = tr.t_s >= 6.0
    err = np.linalg.norm(tr.ekf_pos_ned_m[0, airborne] - target, axis=1)
    assert err.max() < 0.3
    truth = np.linalg.norm(tr.pos_ned_m[airborne] - target, axis=1)
    assert truth.max() < 0.3  # the true position too, the estimator's error included (0.17 m)
    assert np.degrees(np.abs(tr.euler_rad[airborne, :2])).max() < 5.0


def test_flight_starts_disarmed_on_the_ground_then_arms_and_takes_off(
    hover: tuple[Simulator, object],
) -> None:
    _, tr = hover
    assert not tr.armed[0] and tr.armed[-1]
    assert tr.events[0][1] == 10 and 0.5 <= tr.events[0][0] <= 2.0
    assert np.all(tr.rotor_rpm[tr.t_s < 0.9] == 0)
    assert tr.pos_ned_m[0, 2] == 0 and tr.pos_ned_m[-1, 2] < -2.5
    assert tr.label["rotor_count"] == 6 and tr.label["airframe"]["id"] == "ref"
    assert tr.params["FRAME_CLASS"] == 2 and tr.params["SERVO3_FUNCTION"] == 35
    assert tr.battery_v[-1] < tr.battery_v[0] and tr.battery_mah[-1] > 0


def test_halving_the_physics_step_barely_changes_a_flight() -> None:
    a, b = simulate(
        [
            FlightSpec(effects=CLEAN, duration_s=10.0, mission="paper", seed=5, physics_hz=hz)
            for hz in (400, 800)
        ]
    )
    flying = a.t_s >= 3.0
    assert np.abs(a.pos_ned_m - b.pos_ned_m).max() < 0.005  # measured 0.7 mm
    assert np.degrees(np.abs(a.euler_rad[flying, :2] - b.euler_rad[flying, :2])).mean() < 0.5
    ra, rb = a.rotor_rpm[flying].mean(axis=0), b.rotor_rpm[flying].mean(axis=0)
    np.testing.assert_allclose(ra, rb, rtol=0.005)


def test_same_specs_give_bit_identical_flights_and_seeds_differ() -> None:
    specs = [
        FlightSpec(effects=CLEAN, duration_s=4.0, mission="random", wind="moderate", seed=s)
        for s in (1, 2)
    ]
    a, b = simulate(specs), simulate(specs)
    for name in ("pos_ned_m", "esc_rpm", "accel_body_mps2", "ekf_euler_rad", "battery_v"):
        assert np.array_equal(getattr(a[0], name), getattr(b[0], name))
    assert not np.array_equal(a[0].accel_body_mps2, a[1].accel_body_mps2)
    assert a[0].label == b[0].label


def test_trajectory_takes_off_cruises_lands_and_disarms() -> None:
    (tr,) = simulate([FlightSpec(effects=CLEAN, duration_s=36.0, mission="trajectory", seed=2)])
    ev = [e for _, e in tr.events]
    assert ev == [10, 11]
    assert not tr.armed[-1] and tr.pos_ned_m[-1, 2] == 0.0
    assert 9 in [m for _, m in tr.modes]
    assert -tr.pos_ned_m[:, 2].min() > 4.5
    assert np.linalg.norm(tr.vel_ned_mps[:, :2], axis=1).max() > 2.5
    assert tr.esc_rpm[-1].max() == 0.0


def test_airframe_fleet_is_deterministic_and_varied() -> None:
    a, b = draw_airframes(3, 7), draw_airframes(3, 7)
    assert a == b and len({x.id for x in a}) == 3
    ref = reference_airframe()
    for af in a:
        assert 0.9 <= af.mass_kg / ref.mass_kg <= 1.1
        assert all(0.97 <= k / ref.kt[0] <= 1.03 for k in af.kt)
        d = af.to_dict()
        assert d["id"] == af.id and len(d["kt"]) == 6
    assert a[0].kt != a[1].kt


def test_bad_specs_are_refused_with_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="physics_hz"):
        simulate([FlightSpec(effects=CLEAN, physics_hz=300)])
    with pytest.raises(ConfigError, match="mission"):
        simulate([FlightSpec(effects=CLEAN, mission="loop", duration_s=1.0)])
    with pytest.raises(ConfigError, match="airframe"):
        simulate([FlightSpec(effects=CLEAN, frame="quad-x", airframe=reference_airframe("hexa-x"))])


@pytest.mark.parametrize("frame", ["hexa-plus", "quad-x"])
def test_other_frames_take_off_and_hover_level(frame: str) -> None:
    (tr,) = simulate([FlightSpec(effects=CLEAN, frame=frame, duration_s=8.0, wind="light", seed=8)])
    n = frame_by_name(frame).rotor_count
    assert tr.esc_rpm.shape == (tr.t_s.size, n) and tr.label["rotor_count"] == n
    assert tr.params["FRAME_CLASS"] == frame_by_name(frame).frame_class
    assert tr.pos_ned_m[-1, 2] < -2.5
    assert np.degrees(np.abs(tr.euler_rad[tr.t_s > 6.0, :2])).max() < 8.0


def test_simulate_batches_by_frame_and_keeps_the_order() -> None:
    specs = [
        FlightSpec(effects=CLEAN, frame=f, duration_s=1.5, seed=i)
        for i, f in enumerate(["hexa-x", "quad-x", "hexa-x"])
    ]
    traces = simulate(specs)
    assert [t.frame for t in traces] == ["hexa-x", "quad-x", "hexa-x"]
    assert [t.label["seed"] for t in traces] == [0, 1, 2]
    assert [t.rotor_rpm.shape[1] for t in traces] == [6, 4, 6]
    assert all(t.t_s.size == 151 and t.rate_hz == 100.0 for t in traces)
