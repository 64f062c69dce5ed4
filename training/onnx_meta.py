"""Writing an ONNX model with the monitor's metadata: embedded (``metadata_props``) and sidecar."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import onnx

from monitor.model.infer import METADATA_KEY, ModelMeta, read_metadata, sidecar_path

log = logging.getLogger(__name__)


def save_onnx(model: onnx.ModelProto, meta: ModelMeta, path: str | Path) -> Path:
    """Embed ``meta`` into ``model`` (key ``fdi_metadata``), write ``path`` and its sidecar JSON."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = meta.to_json()
    del model.metadata_props[:]
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, text
    model.producer_name = "fdi-train"
    onnx.checker.check_model(model)
    onnx.save(model, str(p))
    sidecar_path(p).write_text(text + "\n")
    return p


def write_card(path: str | Path, **fields: Any) -> None:
    """Write ``fields`` (``ModelMeta`` fields: ``alert_levels``, ``several_rotors``,
    ``rotor_noise``) into the card of the model file, embedded and sidecar; the weights are not
    touched."""
    meta = read_metadata(path)
    save_onnx(onnx.load(str(path)), replace(meta, **fields), path)
    log.info("%s: %s written", path, ", ".join(fields))
