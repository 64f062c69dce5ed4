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
