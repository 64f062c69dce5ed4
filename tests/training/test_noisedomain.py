"""training.noisedomain: the card's training flights measured through the one pipeline, their
largest window noise written into the card, and a folder without those flights refused."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from monitor.errors import FdiError
from monitor.model.infer import read_metadata
from monitor.model.noise import step_noise
from monitor.pipeline.window import log_windows
from training.dataset import list_flights, pipeline_cfg
from training.fixtures import make_test_model
from training.noisedomain import main, training_noise
from training.onnx_meta import save_onnx


def test_the_training_flights_noise_goes_into_the_card(flights_dir: Path, tmp_path: Path) -> None:
    import onnx

    path = make_test_model(tmp_path / "m.onnx", rotor_channel="rpm")
    flights = list_flights(flights_dir)
    train = {f.name: "" for f in flights[:5]}
    meta = replace(read_metadata(path), train_flights=train)
    save_onnx(onnx.load(str(path)), meta, path)
    out = tmp_path / "noise.json"
    assert (
        main(["--model", str(path), "--data", str(flights_dir), "--out", str(out), "--apply"]) == 0
    )
    res = json.loads(out.read_text())
    cfg = pipeline_cfg(10.0, 100, 1, "auto")
    v = np.concatenate(
        [step_noise(log_windows(f.log_path, cfg)[1].x, meta.rotor_index) for f in flights[:5]]
    )
    assert res["flights"] == 5 and res["windows"] == v.size
    assert res["max"] == pytest.approx(float(v.max()), abs=1e-3)
    assert read_metadata(path).noise_max == res["max"]
    save_onnx(onnx.load(str(path)), replace(meta, train_flights={"elsewhere": ""}), path)
    with pytest.raises(FdiError, match="none of the 1 training flights"):
        training_noise(path, flights_dir)


def test_evaluate_judges_as_the_daemon_inside_the_card_s_noise_domain(
    flights_dir: Path, tmp_path: Path
) -> None:
    """A card whose domain half the windows leave: ``fdi-train evaluate`` leaves those windows
    out of its figures and counts them, as the daemon says UNKNOWN for them; with
    ``--noise-margin 0`` every window is scored and no domain is reported."""
    from training.evaluate import evaluate
    from training.onnx_meta import write_card

    path = make_test_model(tmp_path / "m.onnx", rotor_channel="rpm")
    cfg = pipeline_cfg(10.0, 100, 1, "auto")
    flights = list_flights(flights_dir)
    noise = np.concatenate(
        [
            step_noise(log_windows(f.log_path, cfg)[1].x, read_metadata(path).rotor_index)
            for f in flights
        ]
    )
    write_card(path, rotor_noise={"max": float(np.median(noise)) / 2.0, "unit": "rpm"})
    every = evaluate(path, flights_dir, tmp_path / "all", plots=False, threads=1, noise_margin=0)
    inside = evaluate(path, flights_dir, tmp_path / "in", plots=False, threads=1)
    d_all = json.loads((tmp_path / "all" / "details.json").read_text())
    d_in = json.loads((tmp_path / "in" / "details.json").read_text())
    assert d_all["noise_domain"] is None
    dom = d_in["noise_domain"]
    assert dom["margin"] == 2.0 and dom["windows"] == noise.size
    assert 0 < dom["windows_refused"] < dom["windows"]
    assert inside["n_windows"] < every["n_windows"]
    assert d_in["healthy_hours"] < d_all["healthy_hours"]
    report = (tmp_path / "in" / "report.md").read_text()
    assert f"Noise domain: {dom['windows_refused']} of {dom['windows']} windows" in report
    assert "Noise domain" not in (tmp_path / "all" / "report.md").read_text()
