"""training.response: the damage-response fit on calibrated airframes, and its use in
``Model.predict`` (tiny real logs and a tiny real ONNX model)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monitor.errors import FdiError
from monitor.model.infer import Model
from training.fixtures import make_test_model
from training.response import DamagedWindows, corrected, fit_response, fit_slope, write_response

# two airframes whose rotors run up to 5 % off their mean (the CG near rotors 1 and 4 of "a")
SPREADS = {
    "a": (1.05, 0.97, 0.99, 1.04, 0.98, 0.97),
    "b": (0.96, 1.03, 1.01, 0.95, 1.02, 1.03),
}
RESPONSE = -2.0  # the damaged rotor's response grows by this times its log share


def test_fit_slope_recovers_a_known_slope_despite_outliers() -> None:
    rng = np.random.default_rng(0)
    n = 4000
    true = rng.uniform(0.03, 0.2, n)
    rel = rng.choice([-0.04, -0.02, 0.0, 0.02, 0.04], n)
    pred = true * (1 + 1.5 * rel) + rng.normal(0, 0.002, n)
    pred[:400] = 0.0  # a tenth misread for another reason (another rotor named)
    w = DamagedWindows(pred, true, rel, 10, ("a", "b"))
    slope = fit_slope(w)
    assert slope == pytest.approx(1.5, abs=0.15)
    err_before = np.abs(pred[400:] - true[400:]).mean()
    assert np.abs(corrected(w, slope)[400:] - true[400:]).mean() < 0.5 * err_before


def _fleet(folder: Path) -> Path:
    from conftest import write_flight

    from training.protocols import calibrate_airframes

    data, healthy = folder / "data", folder / "healthy"
    data.mkdir()
    healthy.mkdir()
    for i, (af, spread) in enumerate(SPREADS.items()):
        write_flight(healthy, f"h{af}", 500 + i, airframe=af, spread=spread)
        for k, rotor in enumerate((1, 2, 4, 6)):
            write_flight(
                data,
                f"{af}{rotor}",
                510 + 10 * i + k,
                fault=(rotor, 0.1, 4.0),
                airframe=af,
                spread=spread,
                response=RESPONSE,
            )
    calibrate_airframes(healthy, folder / "cal")
    return data


def test_response_fit_end_to_end(tmp_path: Path) -> None:
    data = _fleet(tmp_path)
    # gain 1000/5200: the tiny model reads a fault's 1.2 * s * 5200 rpm deviation as s
    path = make_test_model(tmp_path / "m.onnx", gain=1000.0 / 5200.0)
    fit = fit_response(Model.load(path), data, str(tmp_path / "cal"))
    assert fit.airframes == ("a", "b") and fit.n_flights == 8
    assert fit.slope == pytest.approx(RESPONSE, abs=0.4)
    assert fit.mae_pt_after < 0.5 * fit.mae_pt_before
    write_response(path, fit)
    model = Model.load(path)
    assert model.meta.response_slope == fit.slope
    assert model.meta.training["response_fit"]["airframes"] == ["a", "b"]
    # the same fit from the updated model: it fits without its own correction
    assert fit_response(model, data, str(tmp_path / "cal")).slope == fit.slope


def test_response_fit_needs_two_airframes(tmp_path: Path) -> None:
    from conftest import write_flight

    from training.__main__ import main

    data = _fleet(tmp_path)
    for p in data.glob("b*"):
        p.unlink()
    path = make_test_model(tmp_path / "m.onnx")
    with pytest.raises(FdiError, match="1 airframe"):
        fit_response(Model.load(path), data, str(tmp_path / "cal"))
    write_flight(data, "b9", 599, fault=(3, 0.1, 4.0), airframe="c")
    argv = [
        "response",
        "--model",
        str(path),
        "--data",
        str(data),
        "--calibration",
        str(tmp_path / "cal"),
    ]
    assert main(argv) == 2  # no calibration for airframe c: a clear error, not a crash


def test_evaluate_says_when_a_scored_airframe_fitted_the_correction(
    flights_dir: Path, tmp_path: Path
) -> None:
    import json

    from training.evaluate import evaluate
    from training.protocols import calibrate_airframes
    from training.response import ResponseFit

    calibrate_airframes(flights_dir, tmp_path / "cal")  # the fixture flights are airframe "0"
    path = make_test_model(tmp_path / "m.onnx", gain=1000.0 / 5200.0)
    fit = ResponseFit(-1.0, "x", "h", ("0",), 1, 1, 0.0, 0.0, 0.0, 0.0)
    write_response(path, fit)
    evaluate(path, flights_dir, tmp_path / "rep", calibration=str(tmp_path / "cal"), plots=False)
    details = json.loads((tmp_path / "rep" / "details.json").read_text())
    assert details["response_fit_overlap"] == ["0"] and details["response_slope"] == -1.0
    assert "fitted on scored airframes 0" in (tmp_path / "rep" / "report.md").read_text()
    evaluate(path, flights_dir, tmp_path / "rep2", plots=False)  # no calibration: no correction
    details = json.loads((tmp_path / "rep2" / "details.json").read_text())
    assert details["response_fit_overlap"] == [] and details["response_slope"] == 0.0
