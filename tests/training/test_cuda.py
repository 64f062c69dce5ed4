"""The CUDA path (``--device auto|cuda``): the same function and the same training as on the CPU.
Skipped where torch sees no CUDA device (CI never has one); run on a machine with a GPU:
``.venv/bin/python -m pytest tests/training/test_cuda.py``."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from training.export import export_run
from training.model import STRIDE, build_model, cg_basis, model_args
from training.train import TrainConfig, fit, load_run

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="torch sees no CUDA device")

ROTORS = list(range(12, 18))
EXTRA = {
    "feature_index": [3, 4, 6, 7, 8, 9, 10, 11],
    "rotor_offset": 4500.0,
    "rotor_scale": 400.0,
    "width": 16,
    "hidden": 24,
    "cg_basis": cg_basis("hexa-x"),
}


@pytest.fixture(autouse=True)
def _exact_matmul() -> None:
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False


def test_chunks_on_cuda_are_the_cpu_windows() -> None:
    torch.manual_seed(3)
    net = build_model("compact", model_args("compact", 100, 18, 6, ROTORS, EXTRA))
    with torch.no_grad():
        net.train()
        net(torch.randn(64, 100, 18) * 2.0 + 0.3)
    net.eval()
    n = 9
    x = torch.randn(4, 100 + STRIDE * (n - 1), 18)
    windows = torch.stack([x[:, STRIDE * j : STRIDE * j + 100] for j in range(n)], 1)
    with torch.no_grad():
        want, _ = net(windows.reshape(-1, 100, 18))
        got, _ = net.cuda().forward_chunks(x.cuda(), n)
    torch.testing.assert_close(got.cpu(), want, atol=1e-4, rtol=0)


@pytest.mark.parametrize("chunk", [0, 4], ids=["windows", "chunks"])
def test_fit_on_cuda_learns_and_exports(
    chunk: int, flights_dir: Path, tmp_path: Path, export_parity: Callable[..., None]
) -> None:
    cfg = TrainConfig(
        model="compact",
        epochs=3,
        stride=STRIDE,
        chunk=chunk,
        batch=16,
        val_frac=0.2,
        test_frac=0.25,
        lr=3e-3,
        device="cuda",
        model_extra={
            "cg_free": True,
            "width": 8,
            "hidden": 8,
            "features": ["roll", "pitch", "u", "v", "w", "p", "q", "r"],
        },
    )
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    hist = json.loads((tmp_path / "run" / "history.json").read_text())
    assert len(hist) == 3 and hist[-1]["train_mse"] < hist[0]["train_mse"]
    run = load_run(tmp_path / "run")  # the checkpoint loads on the CPU
    assert next(run.model.parameters()).device.type == "cpu"
    export_parity(tmp_path / "run", export_run(tmp_path / "run", tmp_path / "m.onnx"))
