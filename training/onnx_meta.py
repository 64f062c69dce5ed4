"""Writing an ONNX model with the monitor's metadata: embedded (``metadata_props``) and sidecar."""

from __future__ import annotations

from pathlib import Path

import onnx

from monitor.model.infer import METADATA_KEY, ModelMeta, sidecar_path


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
