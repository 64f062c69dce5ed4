"""Motor-failure detector (monitor.model.failure): each rule on made-up samples, simulated flights
read back from their logs (dead motors named in time, healthy flights quiet), and the ArduPilot
SITL motor-loss logs (the lost motor named first, before ArduPilot's "Potential Thrust Loss")."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from monitor.errors import ConfigError
from monitor.logs.dataflash import DataFlashLog
from monitor.logs.logdata import Sample
from monitor.model.failure import Failure, FailureConfig, FailureDetector, detect_log
from monitor.pipeline.frames import Frame, frame_by_name

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT.parent / "shared" / "data" / "real_logs"
HEXA = frame_by_name("hexa-x")
RATE_HZ = 10.0


def _fly(
    det: FailureDetector,
    pwm_at: object,
    rpm_at: object | None = None,
    seconds: float = 8.0,
    seed: int = 0,
) -> list[Failure]:
    """Push 10 Hz outputs (and ESC RPM) from functions of (t, rng) -> (R,) into the detector."""
    rng = np.random.default_rng(seed)
    out = det.push(Sample("armed", 0.0, {"armed": 1.0}))
    for i in range(int(seconds * RATE_HZ)):
        t = i / RATE_HZ
        pwm = pwm_at(t, rng)  # type: ignore[operator]
        values = {f"c{k + 1}": float(v) for k, v in enumerate(pwm)}
        out += det.push(Sample("motors", t, values))
        if rpm_at is not None:
            for k, r in enumerate(rpm_at(t, rng)):  # type: ignore[operator]
                out += det.push(Sample(f"esc{k + 1}", t + 0.002, {"rpm": float(r)}))
    return out


def _hover(t: float, rng: np.random.Generator) -> np.ndarray:
    return np.round(1550 + 25 * np.sin(t + np.arange(6)) + rng.normal(0, 8, 6))


def _hover_rpm(t: float, rng: np.random.Generator) -> np.ndarray:
    return 4500 + 40 * np.sin(t + np.arange(6)) + rng.normal(0, 20, 6)


def test_healthy_outputs_and_rpm_name_nothing() -> None:
    for seed in range(5):
        assert _fly(FailureDetector(HEXA), _hover, _hover_rpm, 30.0, seed) == []


def test_rpm_collapse_under_a_high_output_is_a_dead_motor() -> None:
    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if t >= 4.0:
            p[2] = 1900
        return p

    def rpm(t: float, rng: np.random.Generator) -> np.ndarray:
        r = _hover_rpm(t, rng)
        if t >= 4.0:
            r[2] = 0.0
        return r

    found = _fly(FailureDetector(HEXA), pwm, rpm)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]
    assert 4.0 <= found[0].t_s <= 4.15
    assert found[0].text == "FDI: motor 3 failed (dead)"


def _turned_down(idle_rpm: float, stop_at: float | None) -> tuple[object, object]:
    """Outputs and RPM of a hexa fighting a lost motor 4: its opposite, motor 3, is turned down
    from hover to MOT_SPIN_MIN (1150 us) over 1 s from 2 s, its speed lagging 0.2 s behind its
    output and ending at ``idle_rpm``; from ``stop_at`` its RPM reads zero, its output unchanged."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        p[2] = max(1150.0, 1550.0 - 400.0 * max(t - 2.0, 0.0))
        return p

    def rpm(t: float, rng: np.random.Generator) -> np.ndarray:
        r = _hover_rpm(t, rng)
        lag = min(max(t - 2.2, 0.0), 1.0)
        r[2] = 4500.0 - (4500.0 - idle_rpm) * lag + rng.normal(0, 20)
        if stop_at is not None and t >= stop_at:
            r[2] = 0.0
        return r

    return pwm, rpm


def test_a_motor_at_spin_min_that_stops_is_dead() -> None:
    """Its output says nothing (already at the floor) and the others' RPM is far above it either
    way: its own envelope (the least it turned at that output) shows the stop."""
    pwm, rpm = _turned_down(1900.0, stop_at=8.0)
    found = _fly(FailureDetector(HEXA), pwm, rpm, 12.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")], found
    assert 8.0 <= found[0].t_s <= 8.25 and "under its least" in found[0].rule
    pwm, healthy = _turned_down(1900.0, stop_at=None)
    for seed in range(3):
        assert _fly(FailureDetector(HEXA), pwm, healthy, 12.0, seed) == []


def test_a_motor_with_no_idle_speed_shows_no_stop_at_spin_min() -> None:
    """A motor that reads almost no speed at MOT_SPIN_MIN (a simulator without the idle effect)
    gives the rule nothing to judge there: no failure, stopped or not."""
    pwm, rpm = _turned_down(150.0, stop_at=8.0)
    assert _fly(FailureDetector(HEXA), pwm, rpm, 12.0) == []


def test_a_stopped_motor_below_the_others_outputs_is_dead() -> None:
    """Motor 2 at 1400 us, under the others' outputs (so not the output rule), reads zero: a
    motor 0.25 above MOT_SPIN_MIN turns at a fifth of full speed whatever its idle speed."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng) + 150.0
        p[1] = 1400.0 + rng.normal(0, 8)
        return p

    def rpm(t: float, rng: np.random.Generator) -> np.ndarray:
        r = _hover_rpm(t, rng) + 500.0
        r[1] = 3000.0 + rng.normal(0, 20) if t < 5.0 else 0.0
        return r

    found = _fly(FailureDetector(HEXA), pwm, rpm)
    assert [(f.motor, f.kind) for f in found] == [(2, "dead")], found
    assert 5.0 <= found[0].t_s <= 5.15


def test_an_rpm_that_no_longer_follows_its_output_is_a_stuck_motor() -> None:
    """From 10 s motor 4's speed is frozen (its telemetry noise goes on) while its output moves
    as the others' do: their speeds follow their outputs, its does not. Before, nothing."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        return np.round(1550 + 60 * np.sin(0.7 * t + np.arange(6)) + rng.normal(0, 8, 6))

    def following(t: float, rng: np.random.Generator) -> np.ndarray:
        return 4500 + 100 * np.sin(0.7 * t + np.arange(6)) + rng.normal(0, 15, 6)

    def rpm(t: float, rng: np.random.Generator) -> np.ndarray:
        r = following(t, rng)
        if t >= 10.0:
            r[3] = 4500 + 100 * np.sin(0.7 * 10.0 + 3) + rng.normal(0, 15)
        return r

    for seed in range(3):
        found = _fly(FailureDetector(HEXA), pwm, rpm, 30.0, seed)
        assert [(f.motor, f.kind) for f in found] == [(4, "stuck")], found
        assert 10.0 < found[0].t_s < 16.0 and "does not follow" in found[0].rule
        assert _fly(FailureDetector(HEXA), pwm, following, 30.0, seed) == []


def test_an_output_demand_aimed_at_one_motor_is_a_dead_motor_without_rpm() -> None:
    """The mixer's answer to losing motor 3 (front right): motor 3 up, its opposite 4 at the floor."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if t >= 4.0:
            p[2], p[3] = 1950, 1150
        return p

    found = _fly(FailureDetector(HEXA), pwm)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]
    assert 4.0 <= found[0].t_s <= 4.35


def test_a_lost_motor_s_demand_that_dips_for_one_sample_is_still_named_in_time() -> None:
    """Motor 3 lost at 4 s, the loop's answer off aim on one sample of every three (a gust on
    the other axis): three hits within four samples name it by 4.4 s. A demand that hits on one
    sample of every two (two within any four) is a manoeuvre, not a loss; asked for in a row
    (``demand_window`` = ``demand_samples``) the dipping demand is never named."""

    def pwm(every: int) -> object:
        def at(t: float, rng: np.random.Generator) -> np.ndarray:
            p = _hover(t, rng)
            if t >= 4.0:
                n = int(round((t - 4.0) * RATE_HZ))
                p[2], p[3] = (1550, 1550) if n % every == every - 1 else (1950, 1150)
            return p

        return at

    found = _fly(FailureDetector(HEXA), pwm(3))
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]
    assert 4.0 <= found[0].t_s <= 4.45
    assert _fly(FailureDetector(HEXA), pwm(2)) == []
    in_a_row = _fly(FailureDetector(HEXA, FailureConfig(demand_window=3)), pwm(3))
    assert in_a_row == []


def test_a_lower_demand_with_the_collective_risen_is_a_lost_motor() -> None:
    """Hexa-X, outputs only, from 4 s: the outputs ask for motor 3's moment at 0.25 (under
    ``demand_min``), its own output and its opposite's apart as a loss makes them. With the
    collective raised 0.06 at the same time (the loop holding the height without that motor's
    thrust) it is named dead within 0.35 s; the same demand at the same collective (a gust's
    moment) is not, nor is it without the rise rule."""

    def pwm(rise_us: float) -> object:
        def at(t: float, rng: np.random.Generator) -> np.ndarray:
            if t < 4.0:
                return _hover(t, rng)
            lost = np.array([1530, 1570, 1730, 1370, 1590, 1510]) + rise_us
            return np.round(lost + rng.normal(0, 3, 6))

        return at

    for seed in range(3):
        found = _fly(FailureDetector(HEXA), pwm(60.0), seed=seed)
        assert [(f.motor, f.kind) for f in found] == [(3, "dead")], found
        assert 4.0 <= found[0].t_s <= 4.35
        assert _fly(FailureDetector(HEXA), pwm(0.0), seed=seed) == []
    off = FailureConfig(demand_rise=10.0)
    assert _fly(FailureDetector(HEXA, off), pwm(60.0)) == []


def test_a_dip_of_the_outputs_in_flight_leaves_the_rules_judging_and_a_landing_ends_them() -> None:
    """One sample with every output under flying_min (a gust, the loop cutting the thrust) just
    before motor 3 is lost: the vehicle is still flying, and the loss is named within 0.35 s.
    Outputs low for flying_s are a landing: the same loss after it waits for the next take-off's
    flying_s."""

    def pwm(dip_s: float, dip_len_s: float) -> object:
        def at(t: float, rng: np.random.Generator) -> np.ndarray:
            p = _hover(t, rng)
            if dip_s <= t < dip_s + dip_len_s:
                p[:] = 1200
            elif t >= dip_s + dip_len_s:
                p[2], p[3] = 1950, 1150
            return p

        return at

    found = _fly(FailureDetector(HEXA), pwm(4.0, 0.1))
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]
    assert 4.1 <= found[0].t_s <= 4.45
    found = _fly(FailureDetector(HEXA), pwm(4.0, 1.5))  # landed at 5.0 s, flying again at 6.5 s
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]
    assert 6.5 <= found[0].t_s <= 6.85


def _stalls(*spans: tuple[float, float]) -> object:
    """Outputs only: the mixer's answer to losing motor 3 during each (start, end) span, hover
    outside them (the motor gives its thrust back)."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if any(a <= t < b for a, b in spans):
            p[2], p[3] = 1950, 1150
        return p

    return pwm


def test_an_output_demand_that_goes_away_and_comes_back_is_an_intermittent_motor() -> None:
    """Outputs only: motor 3's demand for 1 s, gone for 1.5 s, back: dead, then intermittent
    when the demand returns. A dead motor's demand never goes away; a gap too short for the
    outputs to come together (0.3 s), or a demand that does not return, leaves it dead."""
    found = _fly(FailureDetector(HEXA), _stalls((4.0, 5.0), (6.5, 7.5)), seconds=10.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead"), (3, "intermittent")]
    assert 6.5 <= found[1].t_s <= 6.85 and "again" in found[1].rule
    for spans in (((4.0, 5.0), (5.3, 7.5)), ((4.0, 5.0),)):
        found = _fly(FailureDetector(HEXA), _stalls(*spans), seconds=10.0)
        assert [(f.motor, f.kind) for f in found] == [(3, "dead")], (spans, found)
    # the demand back counted as the dead rule counts it: off aim on its second sample (a gust)
    found = _fly(FailureDetector(HEXA), _stalls((4.0, 5.0), (6.5, 6.6), (6.7, 7.5)), seconds=10.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead"), (3, "intermittent")]
    assert 6.5 <= found[1].t_s <= 6.85


def test_a_vehicle_s_trim_is_taken_out_before_its_outputs_are_judged_together() -> None:
    """A healthy hexa whose motor 2 flies 140 us above the others (its CG, its motors): after 6 s
    of healthy flight that trim is learnt and taken out, so motor 3's stalls read intermittent;
    with the stalls from 4 s (too little healthy flight to learn it) the outputs never come
    within 0.1 of their median, and motor 3 stays dead."""

    def trimmed(spans: tuple[tuple[float, float], ...]) -> object:
        stalls = _stalls(*spans)

        def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
            p = stalls(t, rng)  # type: ignore[operator]
            p[1] += 140
            return p

        return pwm

    found = _fly(FailureDetector(HEXA), trimmed(((7.0, 8.0), (9.5, 10.5))), seconds=13.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead"), (3, "intermittent")]
    assert 9.5 <= found[1].t_s <= 9.85
    found = _fly(FailureDetector(HEXA), trimmed(((4.0, 5.0), (6.5, 7.5))), seconds=10.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")]


def test_an_octa_motor_is_intermittent_only_when_its_own_output_comes_back() -> None:
    """An octa can hold a lost motor with every output near the others, so there the motor
    itself tells a recovery: between two stalls of motor 3, its own output back with the others
    and no demand along it is intermittent; held instead a little above the others (90 us, every
    output still within 0.1 of their median, which on a hexa would read as together), it is the
    loop still asking a dead motor for its thrust: dead."""
    octa = frame_by_name("octa-x")
    b = np.array([[m.roll, m.pitch] for m in octa.motors])
    towards = (b / np.linalg.norm(b, axis=1, keepdims=True)) @ (b[2] / np.linalg.norm(b[2]))

    def flight(held_between: bool) -> object:
        def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
            p = np.round(1550 + 25 * np.sin(t + np.arange(8)) + rng.normal(0, 8, 8))
            if 4.0 <= t < 5.0 or 6.5 <= t < 7.5:
                p = p + np.round(150 * towards)
                p[2] += 150
                p[np.argmin(towards)] -= 150
            elif held_between and 5.0 <= t < 6.5:
                p[2] += 90
            return p

        return pwm

    found = _fly(FailureDetector(octa), flight(False), seconds=10.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead"), (3, "intermittent")], found
    assert 6.5 <= found[1].t_s <= 7.5 and "again" in found[1].rule
    found = _fly(FailureDetector(octa), flight(True), seconds=10.0)
    assert [(f.motor, f.kind) for f in found] == [(3, "dead")], found


def test_an_output_pinned_at_spin_min_is_stuck_not_its_opposite_dead() -> None:
    """Outputs only, from 4 s: motor 3 (front left) held at MOT_SPIN_MIN (its speed stuck above
    what the loop asks) and its opposite, motor 4, raised by 0.1: a demand aimed at motor 4
    whose own output the loop barely raised. Motor 3 is named stuck once pinned for 1.5 s;
    without the raised-output check the demand rule names motor 4 dead."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if t >= 4.0:
            p[2], p[3] = 1150, p[3] + 100
        return p

    _stuck_not_dead(HEXA, pwm, 3, "MOT_SPIN_MIN", FailureConfig(demand_own_min=1e-6), 4)


def _stuck_not_dead(
    frame: Frame, pwm: object, stuck: int, side: str, unchecked: FailureConfig, dead: int
) -> None:
    """Over three seeds, the outputs ``pwm`` from 4 s: ``stuck`` named stuck, held at ``side``,
    1.3-1.6 s later; with ``unchecked`` (a check of the demand rule off), ``dead`` named dead."""
    for seed in range(3):
        found = _fly(FailureDetector(frame), pwm, seed=seed)
        assert [(f.motor, f.kind) for f in found] == [(stuck, "stuck")], found
        assert 5.3 <= found[0].t_s <= 5.6 and side in found[0].rule
        without = FailureDetector(frame, unchecked)
        assert [(f.motor, f.kind) for f in _fly(without, pwm, seed=seed)] == [(dead, "dead")]


def test_an_output_wound_to_spin_max_with_the_far_side_level_is_stuck_not_dead() -> None:
    """Quad-X, outputs only, from 4 s: motor 3 (front left) at MOT_SPIN_MAX, its neighbours up
    50 us and its far side (motor 4) down only 80 us, a roll/pitch demand aimed at it: a motor
    frozen a little below what it is asked, whose output the loop winds up. It is named stuck
    once pinned for 1.5 s; without the far-side check the demand rule names it dead; with motor
    4 turned down to MOT_SPIN_MIN (a motor that gives nothing), dead at once."""
    quad = frame_by_name("quad-x")

    def frozen(t: float, rng: np.random.Generator) -> np.ndarray:
        p = np.round(1550 + 25 * np.sin(t + np.arange(4)) + rng.normal(0, 8, 4))
        if t >= 4.0:
            p += (50, 50, 0, -80)
            p[2] = 1950
        return p

    def lost(t: float, rng: np.random.Generator) -> np.ndarray:
        p = frozen(t, rng)
        if t >= 4.0:
            p[3] = 1150
        return p

    _stuck_not_dead(quad, frozen, 3, "MOT_SPIN_MAX", FailureConfig(demand_far_min=1e-6), 3)
    for seed in range(3):
        found = _fly(FailureDetector(quad), lost, seed=seed)
        assert [(f.motor, f.kind) for f in found] == [(3, "dead")] and found[0].t_s <= 4.35


def test_a_demand_with_the_collective_fallen_is_a_stuck_motor_not_its_opposite_dead() -> None:
    """Quad-X, outputs only, from 4 s: motor 3 frozen above what it is asked, turned down to
    MOT_SPIN_MIN, its opposite (motor 4) raised to 0.70 and motors 1 and 2 lowered, the collective
    0.11 below its mean 1-3 s before: the loop takes back the thrust the frozen motor gives.
    Motor 3 is named stuck once pinned for 1.5 s; without the thrust check the demand rule names
    motor 4 dead. A lost motor 4 asked for MOT_SPIN_MAX is named dead at once, the collective
    fallen or not (ArduPilot's mixer lowers the collective itself when an output saturates)."""
    quad = frame_by_name("quad-x")

    def frozen(t: float, rng: np.random.Generator) -> np.ndarray:
        p = np.round(1550 + 25 * np.sin(t + np.arange(4)) + rng.normal(0, 8, 4))
        if t >= 4.0:
            p[:] = (1450, 1450, 1150, 1700)
        return p

    def lost(t: float, rng: np.random.Generator) -> np.ndarray:
        p = frozen(t, rng)
        if t >= 4.0:
            p[:] = (1350, 1350, 1150, 1950)  # the collective 0.10 below
        return p

    _stuck_not_dead(quad, frozen, 3, "MOT_SPIN_MIN", FailureConfig(demand_fall_max=10.0), 4)
    for seed in range(3):
        found = _fly(FailureDetector(quad), lost, seed=seed)
        assert [(f.motor, f.kind) for f in found] == [(4, "dead")] and found[0].t_s <= 4.35


def test_an_octa_holding_a_lost_motor_under_the_demand_threshold_names_it_in_time() -> None:
    """Octa-X, outputs only: from 4 s the outputs ask for motor 3's moment (its side raised, the
    far side lowered, motor 3 and its opposite most) at 0.85 of the demand threshold, as an octa holds a lost
    motor with seven others. Held 2 s it is named dead by the lower, longer demand; held 0.4 s
    (a manoeuvre), not; without the lower demand, not at all."""
    octa = frame_by_name("octa-x")
    b = np.array([[m.roll, m.pitch] for m in octa.motors])
    towards = (b / np.linalg.norm(b, axis=1, keepdims=True)) @ (b[2] / np.linalg.norm(b[2]))

    def flight(held_s: float) -> object:
        def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
            p = np.round(1550 + 25 * np.sin(t + np.arange(8)) + rng.normal(0, 8, 8))
            if 4.0 <= t < 4.0 + held_s:
                p = p + np.round(75 * towards)
                p[2] += 65
                p[np.argmin(towards)] -= 65
            return p

        return pwm

    for seed in range(3):
        found = _fly(FailureDetector(octa), flight(2.0), seconds=10.0, seed=seed)
        assert [(f.motor, f.kind) for f in found] == [(3, "dead")], found
        assert 4.4 <= found[0].t_s <= 5.0
        assert _fly(FailureDetector(octa), flight(0.4), seconds=10.0, seed=seed) == []
        one_tier = FailureDetector(octa, FailureConfig(demand_low_samples=1000))
        assert _fly(one_tier, flight(2.0), seconds=10.0, seed=seed) == []


def test_a_brief_pin_or_a_yaw_pinning_a_spin_direction_names_nothing() -> None:
    """One output at MOT_SPIN_MIN for 1 s, then a 3 s yaw that pins the three CCW motors there:
    healthy manoeuvres, nothing named."""

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if 4.0 <= t < 5.0:
            p[2] = 1150
        if 8.0 <= t < 11.0:
            ccw = np.array([m.rotation for m in HEXA.motors]) < 0
            p[ccw] = 1150
            p[~ccw] += 250
        return p

    for seed in range(3):
        assert _fly(FailureDetector(HEXA), pwm, seconds=16.0, seed=seed) == []


@pytest.mark.parametrize("lost", range(1, 9))
def test_a_lost_coaxial_motor_of_an_octa_quad_is_told_from_its_twin(lost: int) -> None:
    """Octa-quad X: a lost motor's twin on the same arm sits at the same position; the outputs'
    yaw demand (the lost motor's reaction torque asked of the others) names the right one. The
    demand an octa-quad's loss asks (0.35 of a motor's output spread over seven) is under
    hexa-X's threshold: the rule scales it by the frame (``demand_scale``)."""
    frame = frame_by_name("octa-quad-x")
    b = np.array([[m.roll, m.pitch] for m in frame.motors])
    spin = np.array([m.rotation for m in frame.motors], dtype=float)
    j = lost - 1
    # the loop's answer to a lost motor giving 0.45 of the output range: the others make up its
    # roll/pitch moment and its yaw torque, the lost one's output rises with its demand
    moment = np.linalg.solve(b.T @ b, b[j]) * 0.45
    dyaw = 0.45 * spin[j] / 8
    delta = b @ moment + dyaw * spin
    delta[j] = 0.45

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = np.round(1450 + 15 * np.sin(t + np.arange(8)) + rng.normal(0, 5, 8))
        return p + (1000 * delta if t >= 4.0 else 0.0)

    assert _fly(FailureDetector(frame), lambda t, rng: pwm(0.0, rng), seconds=20.0) == []
    found = _fly(FailureDetector(frame), pwm)
    assert [(f.motor, f.kind) for f in found] == [(lost, "dead")]
    assert 4.0 <= found[0].t_s <= 4.35


def test_a_cut_or_held_output_is_forced_and_a_recovering_motor_intermittent() -> None:
    def cut(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        if t >= 4.0:
            p[0] = 1000
        return p

    found = _fly(FailureDetector(HEXA), cut)
    assert [(f.motor, f.kind) for f in found] == [(1, "forced")] and found[0].t_s <= 4.15

    def held(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng) + (80 * np.sin(3 * t) if t >= 4.0 else 0)
        if t >= 4.0:
            p[4] = 1500
        return p

    found = _fly(FailureDetector(HEXA), held)
    assert [(f.motor, f.kind) for f in found] == [(5, "forced")] and found[0].t_s <= 4.45

    def stall(t: float, rng: np.random.Generator) -> np.ndarray:
        r = _hover_rpm(t, rng)
        if 4.0 <= t < 4.3 or 5.0 <= t < 5.2:
            r[1] = 0.0
        return r

    found = _fly(FailureDetector(HEXA), _hover, stall)
    assert [(f.motor, f.kind) for f in found] == [(2, "dead"), (2, "intermittent")]


def test_a_motor_output_taken_away_while_flying_is_forced_and_disarm_clears() -> None:
    det = FailureDetector(HEXA, params={f"SERVO{n}_FUNCTION": 32.0 + n for n in range(1, 7)})
    assert det.set_param(0.0, "SERVO2_FUNCTION", 1.0) == []  # not flying yet
    _fly(det, _hover, seconds=3.0)
    assert det.set_param(3.0, "SERVO2_FUNCTION", 34.0) == []  # still its motor
    assert det.set_param(3.0, "SERVO2_FUNCTION", float("nan")) == []
    found = det.set_param(3.0, "SERVO2_FUNCTION", 1.0)
    assert [(f.motor, f.kind) for f in found] == [(2, "forced")]
    det.push(Sample("armed", 4.0, {"armed": 0.0}))
    assert det.failed == {}


def test_the_motor_is_read_on_its_own_channel() -> None:
    """Motor 1 on output 7: a cut on output 7 names motor 1; output 1 is not a motor."""
    params = {"SERVO1_FUNCTION": 0.0, "SERVO7_FUNCTION": 33.0}
    params.update({f"SERVO{n}_FUNCTION": 32.0 + n for n in range(2, 7)})
    det = FailureDetector(HEXA, params=params)
    assert det.channels == (7, 2, 3, 4, 5, 6)

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        p = _hover(t, rng)
        p = np.concatenate([p, [p[0]]])  # c7 carries motor 1
        p[0] = 1000.0  # output 1: no motor
        if t >= 4.0:
            p[6] = 1000.0
        return p

    found = _fly(det, pwm)
    assert [(f.motor, f.kind) for f in found] == [(1, "forced")]


def test_bad_failure_config_is_refused_by_key() -> None:
    with pytest.raises(ConfigError, match="failure.demand_min"):
        FailureConfig(demand_min=-0.1)
    with pytest.raises(ConfigError, match="failure.bogus"):
        FailureConfig.from_mapping({"bogus": 1})


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Quad-X and hexa-X in strong wind, missions drawn from all four: a dead motor each, and
    healthy twins (the hour-long figures: benchmarks/eval_failure.py)."""
    out = []
    for frame in ("quad-x", "hexa-x"):
        for faults in ("single", "none"):
            d = tmp_path_factory.mktemp(f"{frame}-{faults}")
            _motor_fault_flights(
                d, frame, faults, flights=4, seed=5, duration_s=24.0, wind="strong"
            )
            out += sorted(d.glob("flight_*.bin"))
    return out


def _motor_fault_flights(
    out: Path, frame: str, faults: str, kind: str = "dead", **kw: object
) -> None:
    """``fdi-sitl generate`` of motor faults of ``kind`` (mission mix, random onsets) into
    ``out``."""
    from sitl.generate import GenerateOptions, generate

    generate(
        GenerateOptions(
            out=out,
            frame=frame,
            mission="mix",
            faults=faults,
            kind=kind,
            onset="random",
            jobs=1,
            progress=False,
            **kw,  # type: ignore[arg-type]
        )
    )


@pytest.mark.parametrize("rpm", [True, False], ids=["rpm", "outputs-only"])
def test_simulated_dead_motors_named_within_half_a_second(simulated: list[Path], rpm: bool) -> None:
    missions = set()
    for log in simulated:
        label = json.loads(log.with_suffix(".json").read_text())
        found = detect_log(log, frame_by_name(label["frame"]), rpm=rpm)
        if not label["faults"]:
            assert found == [], (log, found)
            continue
        (fault,) = label["faults"]
        missions.add(label["mission"])
        assert found, (log, label["mission"])
        first = found[0]
        assert (first.motor, first.kind) == (fault["rotor"], "dead"), (log, found)
        assert 0.0 <= first.t_s - fault["onset_s"] <= 0.5, (log, found)
        assert "intermittent" not in {f.kind for f in found}, (log, found)
    assert len(missions) >= 2


@pytest.mark.parametrize("rpm", [True, False], ids=["rpm", "outputs-only"])
def test_simulated_intermittent_motors_said_intermittent(tmp_path: Path, rpm: bool) -> None:
    """ESC desyncs (stalls of 50-500 ms, realistic simulator, hexa-X, seed 7, every mission):
    every motor named is the right one, said dead at its first long stall and then intermittent
    once it comes back: from its RPM, or from the outputs coming together and the demand
    returning (on most flights: from the outputs, stalls too short to ask for the demand show
    nothing)."""
    _motor_fault_flights(
        tmp_path, "hexa-x", "single", "intermittent", flights=6, seed=7, duration_s=30.0
    )
    said = []
    for log in sorted(tmp_path.glob("flight_*.bin")):
        (fault,) = json.loads(log.with_suffix(".json").read_text())["faults"]
        found = detect_log(log, HEXA, rpm=rpm)
        if found:
            assert {f.motor for f in found} == {fault["rotor"]}, (log, found)
            assert found[0].kind == "dead" and found[0].t_s >= fault["onset_s"], (log, found)
            said.append(found[-1].kind)
    assert said.count("intermittent") >= (6 if rpm else 4), said


def test_simulated_stuck_quad_motors_named_from_outputs(tmp_path: Path) -> None:
    """A quad-X has no spare motor: its loop pins a stuck motor's output at a mixer limit within
    seconds. From the outputs alone (realistic simulator, seed 6, every mission) the first
    motor named is the stuck one on every flight that names one, and the pinned-output rule
    names it stuck on most (the demand rule alone would name them dead)."""
    _motor_fault_flights(
        tmp_path, "quad-x", "single", "stuck", flights=8, seed=6, duration_s=30.0, wind="moderate"
    )
    named = []
    for log in sorted(tmp_path.glob("flight_*.bin")):
        (fault,) = json.loads(log.with_suffix(".json").read_text())["faults"]
        found = detect_log(log, frame_by_name("quad-x"), rpm=False)
        if found:
            assert found[0].motor == fault["rotor"] and found[0].t_s >= fault["onset_s"], found
            named.append(found[0].kind)
    assert len(named) >= 6 and named.count("stuck") >= 5, named


def test_simulated_stuck_hexa_motors_named_from_outputs_in_climbs(tmp_path: Path) -> None:
    """A hexa-X flies around a stuck motor with the other five: from the outputs alone
    (realistic simulator, seed 9, every mission) it is named only once the vehicle asks for a
    change of thrust (the collective rule), on half of these flights, and never a wrong
    motor."""
    _motor_fault_flights(
        tmp_path, "hexa-x", "single", "stuck", flights=8, seed=9, duration_s=40.0, wind="moderate"
    )
    named = []
    for log in sorted(tmp_path.glob("flight_*.bin")):
        (fault,) = json.loads(log.with_suffix(".json").read_text())["faults"]
        found = detect_log(log, HEXA, rpm=False)
        if found:
            assert found[0].motor == fault["rotor"] and found[0].t_s >= fault["onset_s"], found
            named.append((found[0].kind, found[0].rule))
    assert sum(kind == "stuck" and "collective" in rule for kind, rule in named) >= 3, named


def test_simulated_second_dead_motor_named_with_rpm(tmp_path: Path) -> None:
    """Two dead motors 1-3 s apart on the realistic simulator (seed 23: flight 5 loses motors 3
    and 4, opposite: the loop has turned 4 down to MOT_SPIN_MIN when it dies): with ESC RPM
    every dead motor is named within 0.5 s of its own onset, and no other motor."""
    _motor_fault_flights(
        tmp_path, "hexa-x", "double", flights=6, seed=23, duration_s=40.0, wind="moderate"
    )
    pairs = set()
    for log in sorted(tmp_path.glob("flight_*.bin")):
        label = json.loads(log.with_suffix(".json").read_text())
        onsets = {f["rotor"]: f["onset_s"] for f in label["faults"]}
        pairs.add(frozenset(onsets))
        found = detect_log(log, HEXA)
        first = {f.motor: f.t_s for f in reversed(found)}
        assert set(first) == set(onsets), (log, found)
        for motor, onset in onsets.items():
            assert 0.0 <= first[motor] - onset <= 0.5, (log, found)
    assert frozenset({3, 4}) in pairs


SITL_LOGS = {  # log: (frame, lost motors)
    "hexax_rrc_sitl_m1_fail_crash.bin": ("hexa-x", {1}),
    "hexax_rrc_sitl_m1m4_fail.bin": ("hexa-x", {1, 4}),
    "hexaplus_rrc_sitl_m3_fail_crash.bin": ("hexa-plus", {3}),
}


@pytest.mark.parametrize("follow_params", [True, False], ids=["params", "outputs-only"])
@pytest.mark.parametrize("name", sorted(SITL_LOGS))
def test_ardupilot_sitl_motor_loss_named_before_ardupilot(name: str, follow_params: bool) -> None:
    path = REAL / name
    if not path.exists():
        pytest.skip(f"{path} absent (the real logs live in ../shared/data/real_logs)")
    frame, lost = SITL_LOGS[name]
    t_ardupilot = min(t for t, m in DataFlashLog(path).messages if "Potential Thrust Loss" in m)
    found = detect_log(path, frame_by_name(frame), follow_params=follow_params)
    before = [f for f in found if f.t_s < t_ardupilot]
    assert before and before[0].motor in lost, found
    assert {f.motor for f in before} == lost, found
    assert all(f.motor in lost for f in found if f.t_s < t_ardupilot + 5.0), found


def test_replay_prints_the_motor_failures() -> None:
    path = REAL / "hexax_rrc_sitl_m1m4_fail.bin"
    if not path.exists():
        pytest.skip(f"{path} absent (the real logs live in ../shared/data/real_logs)")
    exe = ROOT / ".venv" / "bin" / "fdi-monitor"
    cmd = [str(exe), "--connect", str(path)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    tail = r.stdout.split("motor failures (2):", 1)[1].splitlines()
    assert "motor 1 failed (forced)" in tail[1] and "motor 4 failed (forced)" in tail[2]


def _climbing(frozen: int | None, follows: str) -> object:
    """Hexa-X outputs climbing and descending (the collective 0.5 +- 0.06 of the range, a 12 s
    period), with airflow-like noise on the demand. From 6 s, ``frozen`` (1-based) gives the
    same thrust whatever the collective: the loop asks for its mixer column (roll, pitch, yaw)
    in proportion to the collective's change since then (``follows`` "change"), or, for a
    weaker motor, in proportion to the collective itself (``follows`` "thrust", a small share)."""
    cols = np.array([[m.roll, m.pitch, m.rotation] for m in HEXA.motors])

    def pwm(t: float, rng: np.random.Generator) -> np.ndarray:
        c = 0.5 + 0.06 * np.sin(2 * np.pi * t / 12.0)
        demand = rng.normal(0.0, 0.01, 3)  # roll, pitch, yaw that no collective explains
        if frozen is not None and t >= 6.0:
            c0 = 0.5 + 0.06 * np.sin(2 * np.pi * 6.0 / 12.0)
            gain = (c - c0) if follows == "change" else 0.05 * c
            demand = demand + gain * cols[frozen - 1]
        u = c + cols @ demand / 3.0 + rng.normal(0.0, 0.004, 6)
        return np.round(1000.0 + 1000.0 * u)

    return pwm


def test_a_demand_that_follows_the_collective_along_one_motor_is_stuck_from_outputs() -> None:
    """Outputs only, hexa-X: a motor frozen at its speed from 6 s makes the loop ask for its
    roll, pitch and yaw in proportion to the collective's change, and it is named stuck once the
    10 s regressed show enough of it (the right motor, not its opposite or a neighbour); the same climbs
    healthy, or with a weaker motor whose demand follows the thrust itself, name nothing, and
    with ESC RPM the RPM's own stuck rule judges instead."""
    for k in (1, 4, 5):
        found = _fly(FailureDetector(HEXA), _climbing(k, "change"), seconds=30.0, seed=k)
        assert [(f.motor, f.kind) for f in found] == [(k, "stuck")], (k, found)
        assert 8.0 <= found[0].t_s <= 30.0 and "collective" in found[0].rule
    for seed in range(3):
        assert _fly(FailureDetector(HEXA), _climbing(None, ""), seconds=40.0, seed=seed) == []
        assert _fly(FailureDetector(HEXA), _climbing(2, "thrust"), seconds=40.0, seed=seed) == []
    rpm = _fly(FailureDetector(HEXA), _climbing(1, "change"), _hover_rpm, 30.0, seed=1)
    assert all("collective" not in f.rule for f in rpm), rpm
