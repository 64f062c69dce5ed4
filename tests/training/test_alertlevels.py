"""``training.alertlevels``: the choice of a model's alert levels from its validation sweep."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from monitor.errors import FdiError
from monitor.model.infer import Model
from training.alertlevels import LEVEL_GRID, Row, alert_levels, apply, choose, quiet_level
from training.evaluate import evaluate
from training.export import export_run
from training.fixtures import make_test_model
from training.train import TrainConfig, fit


def _rows(smooth: float, alarms: dict[float, int], detected: dict[float, int]) -> list[Row]:
    return [
        Row(
            smooth,
            w,
            alarms.get(w, 0),
            0,
            detected.get(w, 0),
            20,
            10.0 if detected.get(w) else None,
            0.2,
        )
        for w in (0.05, 0.06, 0.07, 0.08, 0.09, 0.10)
    ]


def test_the_quiet_level_is_the_lowest_from_which_every_higher_one_is_quiet() -> None:
    # quiet at 0.06, an alarm again at 0.07: quiet only from 0.08
    rows = _rows(1.0, {0.05: 3, 0.07: 1}, {})
    assert quiet_level(rows) == 0.08
    assert quiet_level(_rows(1.0, {0.10: 1}, {})) is None


def test_the_choice_adds_the_margin_and_keeps_the_averaging_that_detects_most() -> None:
    rows = _rows(1.0, {0.05: 4, 0.06: 2}, {0.08: 5, 0.09: 4}) + _rows(
        5.0, {0.05: 2}, {0.07: 6, 0.08: 3}
    )
    row, quiet = choose(rows, margin=0.01)
    # 1 s: quiet from 0.07, level 0.08 detects 5; 5 s: quiet from 0.06, level 0.07 detects 6
    assert (row.smooth_s, row.warning, quiet) == (5.0, 0.07, 0.06)


def test_a_quiet_default_rule_is_kept() -> None:
    rows = _rows(1.0, {}, {0.05: 9}) + _rows(5.0, {}, {0.06: 12})
    row, quiet = choose(rows, margin=0.01)
    assert (row.smooth_s, row.warning) == (1.0, 0.05) and quiet == 0.05


def test_no_quiet_level_is_an_error() -> None:
    with pytest.raises(FdiError, match="no level"):
        choose(_rows(1.0, {0.10: 1}, {}), margin=0.01)


def test_levels_chosen_on_the_validation_flights_are_the_rule_evaluate_then_uses(
    flights_dir: Path, tmp_path: Path
) -> None:
    """The sweep judges the model's validation flights only; ``apply`` writes the chosen levels
    into the card (the weights untouched), and ``fdi-train evaluate`` judges with them."""
    run_dir = tmp_path / "run"
    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, run_dir, cfg, progress=False)
    onnx_path = export_run(run_dir, tmp_path / "models" / "hexa-x-rpm.onnx")
    before = Model.load(onnx_path)
    res = alert_levels(onnx_path, flights_dir, None, smooths=(1.0, 5.0), threads=1)
    rows = res["sweep"]
    assert len(rows) == 2 * len(LEVEL_GRID) and {r["smooth_s"] for r in rows} == {1.0, 5.0}
    n_val = len(before.meta.val_flights)
    assert f"{n_val} validation flights" in res["alert_levels"]["chosen_on"]
    levels = res["alert_levels"]
    assert levels["warning_severity"] in LEVEL_GRID and levels["smooth_s"] in (1.0, 5.0)
    chosen = next(
        r
        for r in rows
        if r["smooth_s"] == levels["smooth_s"] and r["warning"] == levels["warning_severity"]
    )
    assert chosen["quiet"] and levels["critical_severity"] >= levels["warning_severity"]

    apply([onnx_path], levels)
    after = Model.load(onnx_path)
    assert after.meta.alert_levels == levels
    x = np.random.default_rng(0).normal(5200, 50, (8, 100, 18)).astype(np.float32)
    np.testing.assert_array_equal(after.predict(x).severity, before.predict(x).severity)
    evaluate(onnx_path, flights_dir, tmp_path / "report", plots=False, threads=1)
    used = json.loads((tmp_path / "report" / "details.json").read_text())["decision"]
    assert used["warning_severity"] == levels["warning_severity"]
    assert used["smooth_s"] == levels["smooth_s"]


def test_the_sweep_judges_an_rpm_model_with_its_in_flight_baseline_when_asked(
    flights_dir: Path, tmp_path: Path
) -> None:
    """By default an RPM model's validation flights learn no in-flight baseline (the daemon's
    default); with ``in_flight_baseline`` enabled they do, as the daemon judges them then."""
    from monitor.decision import DecisionConfig
    from monitor.model.baseline import BaselineConfig
    from training.alertlevels import validation_judge

    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    onnx_path = export_run(tmp_path / "run", tmp_path / "models" / "hexa-x-rpm.onnx")
    rule = DecisionConfig(from_model=False)
    j, _ = validation_judge(onnx_path, flights_dir, rule, 1, None)
    assert j.ifb is None
    j, read = validation_judge(onnx_path, flights_dir, rule, 1, None, (), BaselineConfig(True))
    assert j.ifb is not None and j.ifb.enabled and read


def test_a_model_without_validation_flights_is_refused(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "hexa-x-rpm.onnx")
    with pytest.raises(FdiError, match="no validation flights"):
        alert_levels(path, tmp_path, None)


def test_more_healthy_flights_join_the_sweep_and_seen_or_damaged_ones_are_refused(
    flights_dir: Path, tmp_path: Path
) -> None:
    """``--healthy``: flights the card does not name join the quiet-level choice (a healthy
    vehicle whose rotor 2 spins 20 % fast reads as damage, so the level rises); a damaged flight
    there, or one the model trained on (by its log's hash under another name), is an error."""
    import shutil

    from conftest import write_flight

    from sitl.labels import label_path
    from training.alertlevels import extra_healthy_flights
    from training.dataset import list_flights

    run_dir = tmp_path / "run"
    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, run_dir, cfg, progress=False)
    onnx_path = export_run(run_dir, tmp_path / "models" / "hexa-x-rpm.onnx")
    loud = tmp_path / "loud"
    loud.mkdir()
    spread = (1.0, 1.2, 1.0, 1.0, 1.0, 1.0)
    for i in range(3):
        write_flight(loud, f"loud{i}", 9000 + i, spread=spread, duration_s=40.0)
    plain = alert_levels(onnx_path, flights_dir, None, smooths=(1.0,), threads=1)
    more = alert_levels(onnx_path, flights_dir, None, smooths=(1.0,), threads=1, healthy=[loud])
    assert "and 3 healthy flights of loud" in more["alert_levels"]["chosen_on"]
    rows_plain, rows_more = plain["sweep"], more["sweep"]
    assert all(m["healthy_h"] > p["healthy_h"] for p, m in zip(rows_plain, rows_more, strict=True))
    assert sum(r["false_alarms"] for r in rows_more) > sum(r["false_alarms"] for r in rows_plain)
    assert more["alert_levels"]["warning_severity"] >= plain["alert_levels"]["warning_severity"]

    model = Model.load(onnx_path)
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    write_flight(damaged, "hurt", 9100, fault=(3, 0.1, 5.0))
    with pytest.raises(FdiError, match="damaged flights: hurt"):
        extra_healthy_flights(model, [damaged])
    seen = tmp_path / "seen"
    seen.mkdir()
    healthy_trained = next(
        lab
        for lab in list_flights(flights_dir)
        if lab.healthy and lab.name in model.meta.train_flights
    )
    shutil.copy(healthy_trained.log_path, seen / "renamed.bin")
    label = json.loads(label_path(healthy_trained.log_path).read_text())
    (seen / "renamed.json").write_text(json.dumps({**label, "log": "renamed.bin"}))
    with pytest.raises(FdiError, match="has seen: renamed"):
        extra_healthy_flights(model, [seen])
