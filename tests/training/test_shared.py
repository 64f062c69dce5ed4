"""The shared-weight network for every frame (``training.model.RotorShared``): each rotor is judged
by the same weights from its own channels, so renumbering the motors renumbers the estimates, and
``fdi-train export --frame`` gives a trained hexa-X network to a quad-X with the same numbers as
torch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from monitor.errors import FdiError
from monitor.model.infer import Model
from training.export import export_run
from training.model import RotorShared, shared_geometry
from training.train import TrainConfig, fit, load_run

BODY = [
    3,
    4,
    6,
    7,
    8,
    9,
    10,
    11,
]  # roll pitch u v w p q r among pn pe pd roll pitch yaw u v w p q r


def _net(geometry: list[list[float]], rotors: list[int], n_features: int) -> RotorShared:
    torch.manual_seed(0)
    return RotorShared(
        100,
        n_features,
        len(rotors),
        rotors,
        geometry,
        BODY,
        width=16,
        hidden=16,
        rotor_offset=5000.0,
        rotor_scale=500.0,
    ).eval()


def test_renumbering_the_motors_renumbers_the_estimates() -> None:
    geo = shared_geometry("hexa-x")
    net = _net(geo, list(range(12, 18)), 18)
    perm = [3, 0, 5, 1, 4, 2]
    other = _net([geo[k] for k in perm], list(range(12, 18)), 18)
    other.load_state_dict(net.state_dict() | {k: getattr(other, k) for k in ("b", "spin", "along")})
    x = torch.from_numpy(np.random.default_rng(1).normal(size=(4, 100, 18)).astype(np.float32))
    xp = x.clone()
    xp[:, :, 12:] = x[:, :, [12 + k for k in perm]]
    with torch.no_grad():
        a, _ = net(x)
        b, _ = other(xp)
    np.testing.assert_allclose(b.numpy(), a.numpy()[:, perm], atol=1e-5)


def test_a_hexa_network_exported_for_a_quad(flights_dir: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(
        model="shared",
        model_extra={"features": ["roll", "pitch", "u", "v", "w", "p", "q", "r"], "width": 16},
        epochs=1,
        stride=5,
        val_frac=0.2,
        test_frac=0.25,
        threads=1,
    )
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    quad = Model.load(export_run(tmp_path / "run", tmp_path / "quad-x-rpm.onnx", frame="quad-x"))
    meta = quad.meta
    assert (meta.frame, meta.rotor_count, len(meta.feature_names)) == ("quad-x", 4, 16)
    assert meta.training["trained_on_frame"] == "hexa-x"
    x = np.random.default_rng(2).normal(5200, 50, (6, 100, 16)).astype(np.float32)
    z = (x - np.asarray(meta.norm_offset, np.float32)) / np.asarray(meta.norm_scale, np.float32)
    from training.export import for_frame, run_meta

    run = load_run(tmp_path / "run")
    net, _ = for_frame(run.model, run_meta(run, "x"), "quad-x")
    with torch.no_grad():
        mean, _ = net(torch.from_numpy(z))
    expect = np.clip(mean.numpy() * meta.output_scale, 0, 1)
    np.testing.assert_allclose(quad.predict(x).severity, expect, atol=1e-5)


def test_only_a_shared_network_changes_frame(flights_dir: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    with pytest.raises(FdiError, match="only a shared network"):
        export_run(tmp_path / "run", tmp_path / "m.onnx", frame="quad-x")
