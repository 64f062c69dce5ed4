"""``training.realflights``: the real vehicles' logs judged as the daemon judges them, each with a
calibration from its vehicle's other healthy flights only (the real logs are read in place from
../shared and skipped without it)."""

from __future__ import annotations

from pathlib import Path

import pytest

from monitor.decision import DecisionConfig
from monitor.model.infer import PROJECT_MODELS
from training.realflights import BEGIN, END, VEHICLES, outcome, vehicle_calibration, write_section

QUAD_MODEL = PROJECT_MODELS / "quad-x-pwm.onnx"
RRC = next(v for v in VEHICLES if v.key == "rrc")


def test_the_section_is_rewritten_in_place(tmp_path: Path) -> None:
    doc = tmp_path / "real-flights.md"
    doc.write_text("# Real flights\n\nintro\n\n## SITL logs\n\nrows\n")
    write_section(doc, "first\n")
    write_section(doc, "second\n")
    text = doc.read_text()
    assert text.count(BEGIN) == 1 and text.count(END) == 1
    assert "second" in text and "first" not in text and "## SITL logs\n\nrows" in text


def test_a_flight_is_never_calibrated_on_itself(real_logs_dir: Path) -> None:
    for rl in RRC.logs:
        cal, text = vehicle_calibration(real_logs_dir, RRC, rl)
        assert cal is not None
        assert all(rl.name not in s for s in cal.sources), text
        assert cal.n_flights == (1 if rl.healthy else 2)
    single = next(v for v in VEHICLES if v.key == "andy")
    assert vehicle_calibration(real_logs_dir, single, single.logs[0])[0] is None


def _outcomes(real_logs_dir: Path, key: str) -> list[object]:
    if not QUAD_MODEL.exists():
        pytest.skip("models/quad-x-pwm.onnx is not shipped")
    v = next(v for v in VEHICLES if v.key == key)
    return [outcome(real_logs_dir, v, rl, PROJECT_MODELS, DecisionConfig()) for rl in v.logs]


def test_every_real_quad_is_judged_by_the_quad_model(real_logs_dir: Path) -> None:
    """No real quad log is left UNKNOWN for want of a model; each is judged by
    models/quad-x-pwm.onnx for most of its states after the first window."""
    for v in VEHICLES:
        for o in _outcomes(real_logs_dir, v.key):
            assert not o.error, o.error  # type: ignore[attr-defined]
            assert "quad-x-pwm" in o.model, o.unknown_why  # type: ignore[attr-defined]
            # judged for most of its states but the first window's (10 s)
            assert o.valid >= 0.5 * (o.evaluations - 100), o.unknown_why  # type: ignore[attr-defined]


def test_rrc_cut_m1_named_and_every_healthy_flight_learns_its_baseline(
    real_logs_dir: Path,
) -> None:
    """The targets this model meets on the real vehicles (docs/real-flights.md has the rest):
    the 20 mm and 25 mm cuts on M1 named, their take-off damage caught against the calibration
    (the in-flight baseline is not learnt on them); every healthy flight learns its baseline and
    raises no alert (the model card's levels, chosen on simulated validation flights); the andy
    quad raises nothing before its thrust loss at 29.7 s."""
    by_name = {o.log.name: o for o in _outcomes(real_logs_dir, "rrc")}  # type: ignore[attr-defined]
    for cut in ("20mm_straight", "25mm_hover"):
        o = by_name[f"quad_rrc_real_propcut{cut}_1.bin"]
        assert 1 in {r for _, r, lv, _ in o.alerts if lv != "healthy"}, o.alerts
        assert o.baseline.startswith("abandoned") and "against the calibration" in o.baseline
    healthy = [o for o in by_name.values() if o.log.healthy]
    healthy += _outcomes(real_logs_dir, "discuss-0036") + _outcomes(real_logs_dir, "discuss-0039")
    for o in healthy:
        assert o.baseline.startswith("learnt at"), (o.log.name, o.baseline)  # type: ignore[attr-defined]
        assert not [a for a in o.alerts if a[2] != "healthy"], (o.log.name, o.alerts)  # type: ignore[attr-defined]
    (andy,) = _outcomes(real_logs_dir, "andy")
    assert all(t >= 29.7 for t, *_ in andy.alerts), andy.alerts  # type: ignore[attr-defined]
