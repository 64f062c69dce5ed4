"""Checks before the daemon starts: every model it may use opens, and its metadata fits its graph.

A model file that is missing or corrupt, or whose metadata (window, features) does not fit the
graph, is found at start-up, not in the air: ``check_models`` raises ``ConfigError`` naming the key
(``model.path``, ``model.in_flight_path``, ``model.models_dir`` or ``model.noisy_models_dir``) and
the file, so ``fdi-monitor`` refuses to start with exit code 2. A model that opens but fits no
vehicle is not an error here: the engine then says UNKNOWN with the reason ("out of domain").
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from monitor.daemon.config import ModelConfig
from monitor.errors import ConfigError, ModelError
from monitor.model.infer import PROJECT_MODELS, SEVERAL_OFF, Model, noisy_models_folder

log = logging.getLogger(__name__)

__all__ = ["check_model", "check_models"]


def check_model(path: Path, key: str) -> Model:
    """Open ``path`` and run one zero window of its metadata's shape through the graph."""
    try:
        model = Model.load(path)
    except ModelError as exc:
        raise ConfigError(f"{key}: {exc}") from None
    shape = (1, model.meta.window, len(model.meta.feature_names))  # (B, T, F)
    try:
        mean, _ = model.run_raw(np.zeros(shape, dtype=np.float32))
    except Exception as exc:  # onnxruntime raises its own types for a shape it cannot take
        raise ConfigError(
            f"{key}: {path}: the metadata (window {shape[1]}, {shape[2]} features) does not fit "
            f"the graph ({str(exc).splitlines()[0]})"
        ) from None
    if mean.shape[-1] != model.meta.rotor_count:
        raise ConfigError(
            f"{key}: {path}: the graph gives {mean.shape[-1]} outputs, the metadata "
            f"{model.meta.rotor_count} rotors"
        )
    return model


def check_models(cfg: ModelConfig) -> int:
    """Every model the daemon may load; returns how many were checked."""
    n = 0
    own = (
        ("model.path", cfg.path),
        ("model.in_flight_path", cfg.in_flight_path),
        ("model.several_path", "" if cfg.several_path == SEVERAL_OFF else cfg.several_path),
    )
    for key, value in own:
        if value:
            check_model(Path(value), key)
            n += 1
    noisy = noisy_models_folder(cfg.noisy_models_dir, cfg.path)
    if noisy is not None:  # the project's folder may be absent; a folder given must hold one
        n += _check_folder(noisy, "model.noisy_models_dir", required=bool(cfg.noisy_models_dir))
    if cfg.path:
        return n
    folder = Path(cfg.models_dir) if cfg.models_dir else PROJECT_MODELS
    n += _check_folder(folder, "model.models_dir", required=True)
    log.debug("%d model(s) checked", n)
    return n


def _check_folder(folder: Path, key: str, required: bool) -> int:
    """Every model of ``folder`` (``key`` names it in an error); one at least where
    ``required``."""
    found = sorted(folder.glob("*.onnx")) if folder.is_dir() else []
    if required and not found:
        raise ConfigError(f"{key}: no .onnx model in {folder}")
    for p in found:
        check_model(p, key)
    return len(found)
