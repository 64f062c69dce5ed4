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
    """No real quad log is left UNKNOWN for want of a model; each is judged for most of its
    states by models/quad-x-pwm.onnx."""
    for v in VEHICLES:
        for o in _outcomes(real_logs_dir, v.key):
            assert not o.error, o.error  # type: ignore[attr-defined]
            assert "quad-x-pwm" in o.model, o.unknown_why  # type: ignore[attr-defined]
            assert o.valid > 0.5 * o.evaluations, o.unknown_why  # type: ignore[attr-defined]
