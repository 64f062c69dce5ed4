"""Motor and ESC failures in the simulator: dead, forced, stuck, intermittent, on several rotors."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from monitor.errors import ConfigError
from sitl.faults import FaultSpec
from sitl.fly import _parse_fault
from sitl.generate import GenerateOptions, plan_flights
from sitl.labels import failed_at, make_label
from sitl.sim import Simulator
from sitl.spec import FlightSpec
from sitl.trace import FlightTrace

DURATION_S = 8.0
ONSET_S = 5.0
CASES: tuple[tuple[FaultSpec, ...], ...] = (
    (),
    (FaultSpec(1, "dead", 1.0, ONSET_S),),
    (FaultSpec(1, "forced", 1.0, ONSET_S, pwm_us=1000.0),),
    (FaultSpec(1, "stuck", 1.0, ONSET_S),),
    (FaultSpec(1, "intermittent", 1.0, ONSET_S),),
    (FaultSpec(2, "dead", 1.0, ONSET_S), FaultSpec(3, "stuck", 1.0, ONSET_S + 1.0)),
)


@pytest.fixture(scope="module")
def flights() -> tuple[Simulator, list[FlightTrace]]:
    specs = [
        FlightSpec(frame="quad-x", duration_s=DURATION_S, mission="hover", seed=5, faults=c)
        for c in CASES
    ]
    sim = Simulator(specs, record=True)
    sim.step(int(DURATION_S * sim.physics_hz))
    return sim, sim.traces()


def _after(tr: FlightTrace, t0: float, t1: float = 1e9) -> np.ndarray:
    return (tr.t_s >= t0) & (tr.t_s < t1)


def test_a_dead_motor_stops_while_its_output_rises(
    flights: tuple[Simulator, list[FlightTrace]],
) -> None:
    _, tr = flights
    healthy, dead = tr[0], tr[1]
    late = _after(dead, ONSET_S + 0.3)
    assert dead.rotor_rpm[late, 0].max() < 50.0
    assert dead.pwm_us[late, 0].mean() > healthy.pwm_us[late, 0].mean() + 200.0
    before = _after(dead, 3.0, ONSET_S)
    np.testing.assert_allclose(dead.rotor_rpm[before], healthy.rotor_rpm[before])


def test_a_forced_output_shows_its_value_and_drives_the_rotor(
    flights: tuple[Simulator, list[FlightTrace]],
) -> None:
    forced = flights[1][2]
    after = _after(forced, ONSET_S + 0.02)
    assert np.all(forced.pwm_us[after, 0] == 1000.0)
    assert forced.rotor_rpm[_after(forced, ONSET_S + 0.3), 0].max() < 50.0
    assert np.all(forced.pwm_us[_after(forced, 3.0, ONSET_S - 0.02), 0] > 1200.0)


def test_a_stuck_motor_keeps_its_speed_while_the_command_moves(
    flights: tuple[Simulator, list[FlightTrace]],
) -> None:
    stuck = flights[1][3]
    after = _after(stuck, ONSET_S + 0.05)
    rpm = stuck.rotor_rpm[after, 0]
    assert rpm.max() - rpm.min() < 1.0
    assert np.ptp(stuck.pwm_us[after, 0]) > 20.0


def test_intermittent_stalls_last_50_to_500_ms_and_recover(
    flights: tuple[Simulator, list[FlightTrace]],
) -> None:
    tr = flights[1][4]
    after = _after(tr, ONSET_S)
    low = tr.rotor_rpm[after, 0] < 0.2 * tr.rotor_rpm[after, 1]
    assert low.any() and not low.all()
    edges = np.flatnonzero(np.diff(low.astype(int)))
    runs = np.diff(edges)[:: 2 if low[edges[0] + 1] else 1] / tr.rate_hz
    assert runs.size and runs.max() <= 0.5 + 0.1  # the motor spins down, then restarts


def test_two_rotors_fail_apart_and_the_label_names_each_kind(
    flights: tuple[Simulator, list[FlightTrace]],
) -> None:
    sim, tr = flights
    two = tr[5]
    assert two.rotor_rpm[_after(two, ONSET_S + 0.3), 1].max() < 50.0
    label = sim.label(5)
    assert [(f["rotor"], f["kind"], f["onset_s"]) for f in label["faults"]] == [
        (2, "dead", ONSET_S),
        (3, "stuck", ONSET_S + 1.0),
    ]
    keys = ("frame", "faults", "seed", "mission", "wind", "airframe")
    full = make_label(**{k: label[k] for k in keys})
    assert failed_at(full, ONSET_S + 0.5) == {2: "dead"}
    assert failed_at(full, ONSET_S + 1.5) == {2: "dead", 3: "stuck"}
    assert sim.label(2)["faults"][0]["pwm_us"] == 1000.0


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        (FaultSpec(1, "dead", 0.5), "severity"),
        (FaultSpec(1, "forced", 1.0, pwm_us=3000.0), "pwm_us"),
        (FaultSpec(1, "burnt", 1.0), "kind"),
    ],
)
def test_bad_motor_faults_are_refused(fault: FaultSpec, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        fault.check(4)


def test_fly_fault_syntax() -> None:
    f = _parse_fault("3:dead@20")
    assert (f.rotor, f.kind, f.severity, f.onset_s) == (3, "dead", 1.0, 20.0)
    f = _parse_fault("2:forced=1500@17")
    assert (f.kind, f.pwm_us, f.onset_s) == ("forced", 1500.0, 17.0)
    assert _parse_fault("1:forced").pwm_us == 1000.0
    f = _parse_fault("4:0.15@20")
    assert (f.kind, f.severity, f.onset_s) == ("tip_loss", 0.15, 20.0)
    assert (_parse_fault("5:loe=0.3").kind, _parse_fault("5:tip=0.1").kind) == ("loe", "tip_loss")
    assert _parse_fault("6:intermittent@3").kind == "intermittent"
    with pytest.raises(argparse.ArgumentTypeError, match="dead"):
        _parse_fault("3:melted@20")


def test_generate_draws_kinds_on_several_rotors_with_onsets_apart(tmp_path: Path) -> None:
    opts = GenerateOptions(
        out=tmp_path,
        flights=30,
        seed=2,
        frame="hexa-x",
        faults="triple",
        kind="motor",
        onset="random",
        duration_s=60.0,
    )
    opts.check()
    kinds = set()
    for p in plan_flights(opts):
        rotors = [f[0] for f in p.faults]
        onsets = [f[3] for f in p.faults]
        assert len(set(rotors)) == 3
        assert all(b - a >= 1.0 for a, b in zip(onsets, onsets[1:], strict=False))
        for _, kind, sev, _ in p.faults:
            kinds.add(kind)
            assert sev == 1.0 or kind == "loe"
    assert kinds == {"dead", "forced", "stuck", "intermittent", "loe"}
    with pytest.raises(ConfigError, match="kind"):
        GenerateOptions(out=tmp_path, kind="melted").check()
