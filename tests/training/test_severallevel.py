"""``training.severallevel``: the gate level of a model for several damaged rotors, chosen on its
validation flights and, with ``--healthy``, on more healthy flights."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import tiny_config, write_flight

from monitor.errors import FdiError
from training.export import export_run
from training.severallevel import several_level
from training.train import fit


def _model_and_loud_flights(
    flights_dir: Path, tmp_path: Path, rotor_channel: str
) -> tuple[Path, Path]:
    """A one-epoch model of ``rotor_channel`` on ``flights_dir``, and a folder of three healthy
    flights whose rotors 2 and 4 spin 20 % fast (two rotors that read as damaged)."""
    fit(flights_dir, tmp_path / "run", tiny_config(rotor_channel=rotor_channel), progress=False)
    onnx_path = export_run(tmp_path / "run", tmp_path / "models" / f"hexa-x-{rotor_channel}.onnx")
    loud = tmp_path / "loud"
    loud.mkdir()
    for i in range(3):
        write_flight(loud, f"loud{i}", 9000 + i, spread=(1.0, 1.2, 1.0, 1.2, 1.0, 1.0))
    return onnx_path, loud


def test_more_healthy_flights_raise_the_level_and_damaged_ones_are_refused(
    flights_dir: Path, tmp_path: Path
) -> None:
    """Healthy vehicles whose rotors 2 and 4 spin 20 % fast read as two damaged rotors: with them
    the largest second estimate of the states with fewer than two damaged rotors rises, and the
    level with it; a damaged flight among them is an error."""
    onnx_path, loud = _model_and_loud_flights(flights_dir, tmp_path, "rpm")
    plain = several_level(onnx_path, flights_dir, threads=1)
    more = several_level(onnx_path, flights_dir, threads=1, healthy=[loud])
    assert "and 3 healthy flights of loud" in more["several_rotors"]["chosen_on"]
    assert "healthy flights of" not in plain["several_rotors"]["chosen_on"]
    assert more["second_largest_few_max"] > plain["second_largest_few_max"]
    assert more["several_rotors"]["level"] >= plain["several_rotors"]["level"]

    damaged = tmp_path / "damaged"
    damaged.mkdir()
    write_flight(damaged, "hurt", 9100, fault=(3, 0.1, 5.0))
    with pytest.raises(FdiError, match="damaged flights: hurt"):
        several_level(onnx_path, flights_dir, threads=1, healthy=[damaged])


def test_a_motor_output_model_is_judged_without_the_in_flight_baseline(
    flights_dir: Path, tmp_path: Path
) -> None:
    """The daemon gates on a several-rotor model's estimates of the windows as they are (it never
    gives that model the in-flight baseline's calibration), so the level of a motor-output model
    is chosen on that series, not on the one its own in-flight baseline would calibrate."""
    import numpy as np

    from monitor.decision import DecisionConfig
    from monitor.model.baseline import BaselineConfig
    from training.alertlevels import published, validation_judge

    onnx_path, loud = _model_and_loud_flights(flights_dir, tmp_path, "pwm")

    def top_second(ifb: BaselineConfig) -> float:
        decision = DecisionConfig(from_model=False)
        j, read = validation_judge(onnx_path, flights_dir, decision, 1, None, [loud], ifb)
        return max(
            float(np.nanmax(np.sort(s, axis=1)[:, -2]))
            for f, s in zip(read, published(j, read), strict=True)
            if f.lab.healthy
        )

    raw = top_second(BaselineConfig(enabled=False, motor_outputs=False))
    calibrated = top_second(BaselineConfig())
    assert abs(raw - calibrated) > 1e-3  # the baseline changes the series
    got = several_level(onnx_path, flights_dir, threads=1, healthy=[loud])
    assert got["second_largest_few_max"] == pytest.approx(raw, abs=1e-5)


def test_a_second_rotor_with_a_little_damage_counts_as_damaged() -> None:
    """A state whose second damaged rotor has lost 1.5 % of its tip is a state with two damaged
    rotors: its second-largest estimate (that rotor's) must not raise the level that keeps the
    gate shut on states with fewer than two."""
    import numpy as np

    from training.severallevel import second_largest

    sev = np.array(
        [
            [0.10, 0.00, 0.00, 0.08, 0.00, 0.00],  # rotor 1 at 10 %, rotor 4 at 1.5 %
            [0.10, 0.01, 0.00, 0.00, 0.00, 0.00],  # rotor 1 alone
            [0.02, 0.00, 0.00, 0.00, np.nan, 0.00],  # not finite: left out
        ]
    )
    truth = np.array([[0.10, 0, 0, 0.015, 0, 0], [0.10, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]])
    few, many = second_largest(sev, truth)
    assert few == pytest.approx([0.01])
    assert many == pytest.approx([0.08])


def _states(rows: list[tuple[list[float], list[float], list[float]]], n: int = 20):
    """``n`` copies of each (own, several, truth) state, as one flight's series."""
    import numpy as np

    own = np.array([r[0] for r in rows for _ in range(n)])
    several = np.array([r[1] for r in rows for _ in range(n)])
    truth = np.array([r[2] for r in rows for _ in range(n)])
    return [own], [several], [truth]


def test_the_pair_is_sized_best_where_single_faults_keep_their_accuracy() -> None:
    """The several-rotor model sizes two damaged rotors (10 % and 2 %) where the vehicle's model
    reads them low; on a single fault it leaks 1.5 % onto a second rotor and reads the damaged one
    2 points low. Every level down to 2 % opens the gate on the two and sizes them better; below
    it the single fault opens it too and loses its accuracy, so 2 % is kept, not the quiet 4 %."""
    from training.severallevel import sizing_levels

    z = [0.0] * 4
    own, several, truth = _states(
        [
            ([0.07, 0.0, *z], [0.10, 0.02, *z], [0.10, 0.02, *z]),  # two damaged
            ([0.10, 0.0, *z], [0.08, 0.015, *z], [0.10, 0.0, *z]),  # one damaged
        ]
    )
    level, rows = sizing_levels(own, several, truth, quiet=0.04)
    assert level == pytest.approx(0.02)
    by = {r["level"]: r for r in rows}
    assert by[0.04]["many_worst_rotor_within_1pt_pct"] == 0.0
    assert by[0.02]["many_worst_rotor_within_1pt_pct"] == 100.0
    assert by[0.02]["few_largest_loss_pt"] == 0.0
    assert by[0.015]["few_largest_loss_pt"] == 100.0  # the single fault sized by the wrong model
    assert sorted(by) == pytest.approx([0.005 * k for k in range(1, 9)])


def test_a_level_that_names_a_healthy_rotor_more_often_is_not_kept() -> None:
    """Below 3 % the several-rotor model's series opens on states where it reads a healthy rotor
    at 6 %, which the vehicle's model reads healthy: that would name a healthy rotor, so the
    lowest level kept is 3 %, though 1 % would size the two damaged rotors better (the single
    faults' tolerance set aside, so that the naming limit alone decides)."""
    from training.severallevel import sizing_levels

    z = [0.0] * 3
    own, several, truth = _states(
        [
            ([0.07, 0.0, 0.0, *z], [0.10, 0.012, 0.0, *z], [0.10, 0.012, 0.0, *z]),
            ([0.07, 0.0, 0.0, *z], [0.10, 0.03, 0.0, *z], [0.10, 0.03, 0.0, *z]),
            ([0.0, 0.0, 0.0, *z], [0.06, 0.025, 0.0, *z], [0.0, 0.0, 0.015, *z]),
        ]
    )
    level, rows = sizing_levels(own, several, truth, quiet=0.05, tolerance_pt=1000.0)
    by = {r["level"]: r for r in rows}
    assert by[0.01]["many_worst_rotor_within_1pt_pct"] > by[0.03]["many_worst_rotor_within_1pt_pct"]
    assert by[0.025]["states_newly_naming_a_rotor_below_2pct"] > 0
    assert by[0.05]["states_newly_naming_a_rotor_below_2pct"] == 0
    assert level == pytest.approx(0.03)


def test_beside_the_vehicle_model_the_level_comes_with_every_level_of_the_grid(
    flights_dir: Path, tmp_path: Path
) -> None:
    """``--beside``: the vehicle's model read on the same validation windows. Beside itself the
    pair publishes one series at every level, so none sizes better and the quiet level is kept."""
    onnx_path, _ = _model_and_loud_flights(flights_dir, tmp_path, "rpm")
    plain = several_level(onnx_path, flights_dir, threads=1)
    got = several_level(onnx_path, flights_dir, threads=1, beside=onnx_path)
    assert got["quiet_level"] == plain["several_rotors"]["level"]
    assert got["several_rotors"]["level"] == got["quiet_level"]
    assert got["levels"][-1]["level"] == got["quiet_level"]
    assert {r["few_largest_loss_pt"] for r in got["levels"]} == {0.0}
    assert "no lower level sizes" in got["several_rotors"]["chosen_on"]
