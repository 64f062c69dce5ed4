"""Simulated healthy hovers against the realism targets (docs/realism.md), measured by the
same ``sitl.realism`` code that reads the real logs. With the effects on the targets are met; with
them off (the simulator's clean physics) they are not, so the test can fail."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl.dflog import LogWriter, write_log
from sitl.effects import EFFECT_NAMES, Effects
from sitl.faults import FaultSpec
from sitl.realism import LOUD_STEP_US, QUIET_STEP_US, cut_effect, flat, log_stats, targets
from sitl.sim import FlightSpec, Simulator, simulate

# the per-flight targets, which a few short flights can show (the medians of the RCOU step,
# the spread and the battery need many flights: the slow test)
QUICK = (
    "rcou_std_12_47us",
    "rcou_share_above_1hz_55pct",
    "rate_rp_std_4_9dps",
    "rate_band_2dps",
    "xkf1_step_0.009_0.035",
    "stream_rate_9.5_10hz",
    "jitter_1_2ms",
    "vibe_x_within_2x",
    "vibe_y_within_2x",
    "vibe_z_within_2x",
)


def _hovers(
    tmp: Path, frame: str, n: int, effects: Effects, duration_s: float = 30.0, seed: int = 500
) -> list[dict]:
    specs = [
        FlightSpec(
            frame=frame, mission="hover", duration_s=duration_s, seed=seed + i, effects=effects
        )
        for i in range(n)
    ]
    return [_stats(tr, tmp / f"{frame}_{i}.bin") for i, tr in enumerate(simulate(specs))]


def _stats(tr, path: Path) -> dict:
    """A flight's realism statistics with its vehicle's ``quiet`` draw (as ``fdi-sitl realism``
    reads it from the label)."""
    return {**log_stats(write_log(tr, path)), "quiet": bool(tr.label["realism"].get("quiet"))}


CUT = (FaultSpec(1, "tip_loss", 0.2, 0.0, "all"),)  # 20 % of the span: 25 mm of a 10-inch prop
QUICK_S = 26.0


@pytest.fixture(scope="module")
def quad(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    """Four healthy quad hovers, then two healthy/cut pairs of one vehicle each: one batch."""
    specs = [
        FlightSpec(frame="quad-x", mission="hover", duration_s=QUICK_S, seed=500 + i)
        for i in range(4)
    ]
    for seed in (700, 701):
        specs.append(FlightSpec(frame="quad-x", mission="hover", duration_s=QUICK_S, seed=seed))
        specs.append(
            FlightSpec(frame="quad-x", mission="hover", duration_s=QUICK_S, seed=seed, faults=CUT)
        )
    tmp = tmp_path_factory.mktemp("quad")
    return [_stats(tr, tmp / f"{i}.bin") for i, tr in enumerate(simulate(specs))]


def test_default_quad_hovers_meet_the_targets(quad: list[dict]) -> None:
    got = targets(quad[:4])
    assert {k: got[k] for k in QUICK if not got[k]} == {}


def test_default_hexa_hovers_meet_the_targets(tmp_path: Path) -> None:
    got = targets(_hovers(tmp_path, "hexa-x", 4, Effects(), duration_s=QUICK_S))
    assert {k: got[k] for k in QUICK if not got[k]} == {}


def test_without_the_effects_the_targets_are_missed(tmp_path: Path) -> None:
    got = targets(_hovers(tmp_path, "quad-x", 3, Effects.none(), duration_s=QUICK_S))
    missed = [k for k in QUICK if not got[k]]
    assert len(missed) >= 8, missed


def test_the_airflow_moments_make_the_real_wander(tmp_path: Path) -> None:
    """The slow share wander of the real quads (10 s means, 8-12 us) comes from the airflow
    effect: with it the median of four 45 s hovers is inside the target, without it below."""
    on = targets(_hovers(tmp_path, "quad-x", 4, Effects(), duration_s=45.0, seed=520))
    off = targets(
        _hovers(tmp_path, "quad-x", 4, Effects.without("airflow"), duration_s=45.0, seed=520)
    )
    assert on["rcou_wander_median_within_2x"]
    assert not off["rcou_wander_median_within_2x"]


def test_the_drawn_rcou_step_covers_the_real_range(tmp_path: Path) -> None:
    """The draw reaches the real vehicles' 6.6-46 us: of 200 drawn quad-X vehicles, the quiet one
    with the least vibration steps by 10 us or less, one of the five with the most by 40 us or
    more."""
    specs = [
        FlightSpec(frame="quad-x", mission="hover", duration_s=30.0, seed=s) for s in range(200)
    ]
    draws = Simulator(specs).realism

    def level(i: int) -> float:
        return float(sum(draws[i].accel_vib_mps2))

    quiet = min((i for i in range(200) if draws[i].quiet), key=level)
    loud = sorted(range(200), key=level)[-5:]
    picked = [specs[quiet]] + [specs[i] for i in loud]
    steps = [flat(x)["rcou_step_us"] for x in _hovers_of(tmp_path, picked)]
    assert steps[0] <= QUIET_STEP_US and max(steps[1:]) >= LOUD_STEP_US, steps


def _hovers_of(tmp: Path, specs: list[FlightSpec]) -> list[dict]:
    return [_stats(tr, tmp / f"v{i}.bin") for i, tr in enumerate(simulate(specs))]


def test_a_cut_propeller_looks_like_the_real_25mm_cut(quad: list[dict]) -> None:
    for k in (4, 6):
        eff = cut_effect(quad[k], quad[k + 1])
        assert 0.8 <= eff["rate_std_ratio"] <= 1.25, eff
        assert eff["vibe_ratio"] <= 1.1, eff
        assert eff["cut_motor"] == 1 and 45 <= eff["cut_motor_offset_us"] <= 90, eff


@pytest.mark.parametrize("name", EFFECT_NAMES)
def test_each_switch_turns_its_effect_off(name: str) -> None:
    spec = FlightSpec(frame="quad-x", duration_s=2.0, seed=3, effects=Effects.without(name))
    sim = Simulator([spec], record=True)
    sim.step(sim.physics_hz)
    draws = sim.realism[0]
    assert draws.effects[name] is False
    if name == "vibration":
        assert sim.vibration is None and draws.frame_hz == ()
    if name == "asymmetry":
        assert not sim.vehicle.has_tilt and not draws.esc_offset_us
    if name == "battery":
        assert sim.ctrl.compensate is None and draws.polar_r_ohm == 0.0
    if name == "estimator":
        assert draws.ekf_vel_fast_mps == 0.0 and not sim.ekf.fast.any()
    if name == "pilot":
        assert sim._pilot is None
    if name == "airflow":
        assert sim.airflow is None and draws.airflow_moment == (0.0, 0.0, 0.0)
    if name == "cut":
        assert type(sim._model).__name__ == "PhysicalFaults"
    if name == "idle":
        assert sim.effects.idle is False
    if name == "log_format":
        with LogWriter(Path("/dev/null"), "quad-x", realism=sim.label(0)["realism"]) as w:
            assert w.realism is None
    on = Simulator([FlightSpec(frame="quad-x", duration_s=2.0, seed=3)])
    assert on.realism[0].effects[name] is True


PER_FLIGHT = {  # target -> (statistic, low, high), each flight
    "rcou_std_12_47us": ("rcou_std_us", 12, 47),
    "rcou_share_above_1hz_55pct": ("rcou_share_above_1hz", 0.55, 1.0),
    "rate_rp_std_4_9dps": ("rate_rp_std_dps", 4, 9),
    "rate_band_2dps": ("rate_roll_band_dps", 2, np.inf),
    "imu_share_above_2hz_70pct": ("imu_gyro_share_above_2hz", 0.70, 1.0),
    "xkf1_step_0.009_0.035": ("ekf_vel_step_std_mps", 0.009, 0.035),
    "stream_rate_9.5_10hz": ("rcou_rate_hz", 9.5, 10.0),
    "jitter_1_2ms": ("rcou_jitter_ms", 1.0, 2.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("frame", ["quad-x", "hexa-x"])
def test_twenty_hovers_meet_every_target(tmp_path: Path, frame: str) -> None:
    """The medians exactly; each per-flight target on all but at most 2 of the flights of the
    vehicles that are not quiet (a draw of 20 vehicles has its tails: docs/realism.md gives the
    figures of its 20 + 20)."""
    stats = _hovers(tmp_path, frame, 20, Effects(), duration_s=45.0, seed=900)
    got = targets(stats)
    # the step's range is the draw's (test_the_drawn_rcou_step_covers_the_real_range): 20
    # vehicles hold one quiet one at most, at any level of its range
    skip = {*PER_FLIGHT, "rcou_step_range_covers_real"}
    assert {k: v for k, v in got.items() if not v and k not in skip} == {}
    flat_stats = [flat(s) for s in stats if not s["quiet"]]
    for key, (stat, lo, hi) in PER_FLIGHT.items():
        inside = sum(lo <= x[stat] <= hi for x in flat_stats)
        assert inside >= len(flat_stats) - 2, (key, sorted(round(x[stat], 3) for x in flat_stats))
