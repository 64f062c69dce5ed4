"""``fdi-train evaluate --ray``: the logs read on a local Ray of 2 workers, the same scores."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

if importlib.util.find_spec("ray") is None:
    pytest.skip("Ray runs need the fleet extra: pip install '.[fleet]'", allow_module_level=True)
pytest.importorskip("torch", reason="fdi-train needs the train extra")

from training.evaluate import evaluate  # noqa: E402
from training.fixtures import make_test_model  # noqa: E402

FIXTURES = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "daemon"


def test_evaluate_on_ray_scores_as_serially(ray_local: None, tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    for name in ("hover_r4_tip15_at15s", "hover_healthy"):
        for ext in (".bin", ".json"):
            shutil.copy(FIXTURES / f"{name}{ext}", data / f"{name}{ext}")
    model = make_test_model(tmp_path / "hexa-x-rpm.onnx", bias=-0.03)
    serial = evaluate(model, data, tmp_path / "serial", plots=False, threads=1)
    on_ray = evaluate(model, data, tmp_path / "ray", plots=False, threads=1, ray="")
    assert serial["n_flights"] == on_ray["n_flights"] == 2
    assert json.dumps(serial, sort_keys=True, default=str) == json.dumps(
        on_ray, sort_keys=True, default=str
    )
