"""Rotor faults: the blade-element factors, and what a damaged rotor does to a hovering vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from monitor.errors import ConfigError
from sitl.effects import Effects
from sitl.faults import FaultSpec, PhysicalFaults
from sitl.sim import Simulator
from sitl.spec import FlightSpec
from sitl.trace import FlightTrace

CLEAN = Effects.none()  # the physics without the realism effects

SEVERITIES = (0.05, 0.10, 0.20, 0.30)
HOVER_S = 12.0
STEADY_FROM_S = 7.0


def test_tip_loss_factors_follow_blade_element_theory() -> None:
    m = PhysicalFaults()
    f = 0.2
    all_ = m.factors(FaultSpec(1, "tip_loss", f, blades="all"), 2, 0.007, 0.127)
    one = m.factors(FaultSpec(1, "tip_loss", f, blades="one"), 2, 0.007, 0.127)
    assert all_.thrust == pytest.approx((1 - f) ** 3)
    assert all_.torque == pytest.approx((1 - f) ** 4)
    assert one.thrust == pytest.approx(1 - 0.5 * (1 - (1 - f) ** 3))
    assert one.imbalance_kgm > 5 * all_.imbalance_kgm > 0
    assert all_.speed > 1.0
    loe = m.factors(FaultSpec(1, "loe", 0.19), 2, 0.007, 0.127)
    assert loe.speed == pytest.approx(0.9) and loe.thrust == 1.0


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        (FaultSpec(7, severity=0.1), "rotor"),
        (FaultSpec(1, severity=0.31), "severity"),
        (FaultSpec(1, kind="bent", severity=0.1), "kind"),
        (FaultSpec(1, severity=0.1, blades="two"), "blades"),
        (FaultSpec(1, severity=0.1, onset_s=-1.0), "onset"),
    ],
)
def test_bad_faults_are_refused(fault: FaultSpec, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        fault.check(6)


@pytest.fixture(scope="module")
def tip_loss() -> tuple[Simulator, list[FlightTrace], list[tuple[int, float]]]:
    """One batch: a healthy hover and every rotor at every severity, damaged from the start."""
    cases = [(0, 0.0)] + [(r, s) for r in range(1, 7) for s in SEVERITIES]
    specs = [
        FlightSpec(
            effects=CLEAN,
            duration_s=HOVER_S,
            mission="hover",
            seed=11,
            faults=() if r == 0 else (FaultSpec(r, "tip_loss", s),),
        )
        for r, s in cases
    ]
    sim = Simulator(specs, record=True)
    sim.step(int(HOVER_S * sim.physics_hz))
    return sim, sim.traces(), cases


def _excess(x: np.ndarray, rotor: int) -> float:
    others = np.delete(x, rotor - 1)
    return float(x[rotor - 1] / others.mean() - 1.0)


def test_single_rotor_tip_loss_stays_controlled_and_shows_on_the_damaged_rotor(
    tip_loss: tuple[Simulator, list[FlightTrace], list[tuple[int, float]]],
) -> None:
    sim, traces, cases = tip_loss
    excess: dict[int, list[float]] = {}
    for i, ((rotor, sev), tr) in enumerate(zip(cases, traces, strict=True)):
        steady = tr.t_s >= STEADY_FROM_S
        assert np.degrees(np.abs(tr.euler_rad[steady, :2])).max() < 5.0, (rotor, sev)
        target = sim.mission.reference(HOVER_S)[0][:, i]
        assert np.linalg.norm(tr.pos_ned_m[steady] - target, axis=1).max() < 0.6, (rotor, sev)
        if rotor == 0:
            continue
        rpm = tr.esc_rpm[steady].mean(axis=0)
        pwm = tr.pwm_us[steady].mean(axis=0)
        assert np.argmax(rpm) == rotor - 1, (rotor, sev, rpm)
        assert np.argmax(pwm) == rotor - 1, (rotor, sev, pwm)
        trim = sim.hover_trim(i)
        sim_excess, trim_excess = _excess(rpm, rotor), _excess(trim["rpm"], rotor)
        assert sim_excess == pytest.approx(trim_excess, rel=0.10), (rotor, sev)
        assert _excess(pwm - 1000, rotor) == pytest.approx(
            _excess(trim["pwm_us"] - 1000, rotor), rel=0.10
        )
        excess.setdefault(rotor, []).append(sim_excess)
    for rotor, ex in excess.items():
        assert all(b > a for a, b in zip(ex, ex[1:], strict=False)), (rotor, ex)


def test_labels_record_the_faults(
    tip_loss: tuple[Simulator, list[FlightTrace], list[tuple[int, float]]],
) -> None:
    _, traces, cases = tip_loss
    assert traces[0].label["faults"] == []
    rotor, sev = cases[5]
    assert traces[5].label["faults"] == [
        {"rotor": rotor, "kind": "tip_loss", "severity": sev, "onset_s": 0.0, "blades": "all"}
    ]


def test_mid_flight_onset_one_blade_imbalance_and_loss_of_effectiveness() -> None:
    specs = [
        FlightSpec(effects=CLEAN, duration_s=12.0, seed=4),
        FlightSpec(
            effects=CLEAN,
            duration_s=12.0,
            seed=4,
            faults=(FaultSpec(2, "tip_loss", 0.15, onset_s=7.0),),
        ),
        FlightSpec(
            effects=CLEAN,
            duration_s=12.0,
            seed=4,
            faults=(FaultSpec(2, "tip_loss", 0.15, 7.0, "one"),),
        ),
        FlightSpec(
            effects=CLEAN, duration_s=12.0, seed=4, faults=(FaultSpec(5, "loe", 0.3, onset_s=7.0),)
        ),
    ]
    sim = Simulator(specs, record=True)
    sim.step(int(12.0 * sim.physics_hz))
    healthy, cut, one, loe = sim.traces()
    before = (cut.t_s > 5.0) & (cut.t_s < 7.0)
    after = cut.t_s > 9.0
    np.testing.assert_array_equal(cut.esc_rpm[cut.t_s < 7.0], healthy.esc_rpm[healthy.t_s < 7.0])
    rise = cut.esc_rpm[after, 1].mean() / cut.esc_rpm[before, 1].mean()
    assert rise > 1.05
    # a cut on one blade leaves a rotating imbalance: vibration rises; a rebalanced cut barely
    vibe = {
        n: np.linalg.norm(t.vibe_mps2[after], axis=1).mean()
        for n, t in [("h", healthy), ("all", cut), ("one", one)]
    }
    assert vibe["one"] > 3.0 * vibe["h"]
    assert vibe["h"] < vibe["all"] < 1.5 * vibe["h"]
    # loss of effectiveness: the motor output rises most on that rotor, its speed stays near trim
    pwm = loe.pwm_us[after].mean(axis=0)
    assert np.argmax(pwm) == 4
    np.testing.assert_allclose(loe.esc_rpm[after].mean(axis=0), sim.hover_trim(3)["rpm"], rtol=0.02)


def test_set_fault_at_run_time_takes_effect_and_is_labelled() -> None:
    sim = Simulator([FlightSpec(effects=CLEAN, duration_s=10.0, seed=2)], record=True)
    sim.step(int(6.0 * sim.physics_hz))
    rpm_before = sim.snapshot()["esc_rpm"][0].copy()
    sim.set_fault(0, FaultSpec(4, "tip_loss", 0.2))
    sim.step(int(3.0 * sim.physics_hz))
    snap = sim.snapshot()
    assert snap["esc_rpm"].shape == (1, 6) and snap["ekf_pos_ned_m"].shape == (1, 2, 3)
    assert snap["esc_rpm"][0, 3] > 1.08 * rpm_before[3]
    (tr,) = sim.traces()
    assert tr.label["faults"][0]["onset_s"] == pytest.approx(6.0)
