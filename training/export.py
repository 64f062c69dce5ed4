"""``fdi-train export RUN --out models/NAME.onnx [--metrics REPORT/metrics.json]``.

Rebuilds the network from ``RUN/ckpt.pt``, exports it to ONNX (input ``x`` (B, T, F) normalised,
outputs ``mean`` and ``log_var`` (B, R), dynamic batch) and writes the metadata the monitor needs
(``monitor.model.infer.ModelMeta``): embedded in the file and as the sidecar ``NAME.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import io
import json
import logging
import subprocess
import warnings
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnx.numpy_helper
import torch

from monitor.errors import FdiError
from monitor.model.infer import ModelMeta
from training.model import fused
from training.onnx_meta import save_onnx
from training.onnxform import conv2d_form
from training.train import Z90, Run, load_run

log = logging.getLogger(__name__)

HEADLINE = (
    "per_rotor_acc_1pt",
    "all_rotors_acc_1pt",
    "isolation_acc",
    "per_rotor_mae_pt",
    "healthy_false_alarm_per_hour",
    "healthy_flight_hours",
    "detection_delay_s",
    "n_faults",
    "missed_faults",
    "interval_coverage_90",
    "zero_floor",
    "n_flights",
    "split",
)


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).parent,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def flush_onnx_subnormals(proto: onnx.ModelProto) -> int:
    """Set the exported graph's subnormal float32 initializers (|v| < 1.2e-38) to zero, in place.

    Numerically nothing changes, but a CPU computes with subnormals many times slower. Weight
    decay leaves them in the network, and the exporter makes more when it folds each batch norm
    into its convolution (a folded weight can be subnormal where neither factor was): the shipped
    models had 4,800-8,800 and ran 1.8-2.6x slower. Flushing the graph, not the network, catches
    both and leaves the caller's network untouched. Returns how many."""
    n = 0
    tiny = np.finfo(np.float32).tiny
    for init in proto.graph.initializer:
        if init.data_type != onnx.TensorProto.FLOAT:
            continue
        a = onnx.numpy_helper.to_array(init)
        sub = (a != 0) & (np.abs(a) < tiny)
        if sub.any():
            n += int(sub.sum())
            init.CopyFrom(
                onnx.numpy_helper.from_array(np.where(sub, 0, a).astype(np.float32), init.name)
            )
    return n


def to_onnx(
    model: torch.nn.Module, window: int, n_features: int, *, conv2d: bool = True
) -> onnx.ModelProto:
    """The network as an ONNX model (opset 17, TorchScript exporter, dynamic batch): its
    inference form (``training.model.fused``: the same function in fewer nodes), subnormal weights
    flushed to zero (``flush_onnx_subnormals``), its convolutions written in two dimensions
    (``training.onnxform.conv2d_form``; ``conv2d=False`` keeps them as exported, for the
    benchmark's side-by-side). The caller's network is not changed."""
    model.eval()
    model = fused(model)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (torch.zeros(2, window, n_features),),
            buf,
            input_names=["x"],
            output_names=["mean", "log_var"],
            dynamic_axes={"x": {0: "batch"}, "mean": {0: "batch"}, "log_var": {0: "batch"}},
            opset_version=17,
            dynamo=False,
        )
    proto = onnx.load_from_string(buf.getvalue())
    if n := flush_onnx_subnormals(proto):
        log.info("flushed %d subnormal weights to zero", n)
    if conv2d:
        conv2d_form(proto)
    return proto


def run_meta(run: Run, name: str, metrics: dict[str, Any] | None = None) -> ModelMeta:
    dm = run.data_meta
    return ModelMeta(
        name=name,
        version=dt.datetime.now(dt.UTC).strftime("%Y%m%d.%H%M"),
        arch=run.arch,
        frame=str(dm["frame"]),
        rotor_count=int(dm["rotor_count"]),
        rotor_channel=str(dm["rotor_channel"]),
        rate_hz=float(dm["rate_hz"]),
        window=int(dm["window"]),
        feature_names=tuple(dm["feature_names"]),
        norm_offset=tuple(run.norm_offset),
        norm_scale=tuple(run.norm_scale),
        output_scale=float(run.cfg.output_scale),
        output_offset=0.0,
        interval_z=Z90,
        interval_gain=float(run.interval_gain),
        baseline_share=tuple(run.baseline_share),
        data_manifest_hash=str(dm.get("manifest_hash", "")),
        git_commit=git_commit(),
        created_utc=dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        metrics={k: metrics[k] for k in HEADLINE if k in metrics} if metrics else {},
        training={
            "split": run.split,
            "stride": int(dm["stride"]),
            "n_flights": int(dm.get("n_flights", 0)),
            "n_windows": int(dm.get("n_windows", 0)),
            "config": {k: v for k, v in asdict(run.cfg).items() if k != "model_extra"},
        }
        | ({"ensemble_members": len(run.args["members"])} if run.arch == "ensemble" else {}),
        train_flights=dict(run.seen_flights.get("train", {})),
        val_flights=dict(run.seen_flights.get("val", {})),
    )


def for_frame(model: Any, meta: ModelMeta, frame: str) -> tuple[Any, ModelMeta]:
    """A ``shared`` network and its card for another frame: the same weights with that frame's
    geometry, its rotor columns normalised as the training frame's were."""
    from monitor.pipeline.frames import frame_by_name
    from training.model import SHARED_BODY, RotorShared, retarget

    if not isinstance(model, RotorShared):
        raise FdiError(f"--frame: only a shared network serves another frame, not {meta.arch!r}")
    n = frame_by_name(frame).rotor_count
    base = [i for i, f in enumerate(meta.feature_names) if not f.startswith("rotor")]
    r0 = meta.rotor_index[0]
    names = tuple(meta.feature_names[i] for i in base) + tuple(f"rotor{k + 1}" for k in range(n))
    offset = tuple(meta.norm_offset[i] for i in base) + (meta.norm_offset[r0],) * n
    scale = tuple(meta.norm_scale[i] for i in base) + (meta.norm_scale[r0],) * n
    rotor_index = list(range(len(base), len(base) + n))
    new = dataclasses.replace(
        meta,
        frame=frame,
        rotor_count=n,
        feature_names=names,
        norm_offset=offset,
        norm_scale=scale,
        baseline_share=(1.0,) * n,
        training={**meta.training, "trained_on_frame": meta.frame},
    )
    body = [names.index(f) for f in SHARED_BODY]
    return retarget(model, frame, rotor_index, body, len(names)), new


def export_run(
    run_dir: str | Path,
    out: str | Path,
    name: str | None = None,
    metrics: dict[str, Any] | None = None,
    frame: str | None = None,
    alert_levels: dict[str, Any] | None = None,
) -> Path:
    run = load_run(run_dir)
    out = Path(out)
    meta = run_meta(run, name or out.stem, metrics)
    if alert_levels:
        meta = replace(meta, alert_levels=alert_levels)
    model = run.model
    if frame is not None and frame != meta.frame:
        model, meta = for_frame(model, meta, frame)
    proto = to_onnx(model, meta.window, len(meta.feature_names))
    path = save_onnx(proto, meta, out)
    log.info("exported %s (%.1f kB)", path, path.stat().st_size / 1024)
    return path


def _json_file(path: str, what: str) -> dict[str, Any]:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FdiError(f"{what} file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise FdiError(f"{what} file {path}: expected a JSON object")
    return data


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train export", description=__doc__.split("\n")[0])
    parser.add_argument("run", help="run folder from fdi-train fit")
    parser.add_argument("--out", required=True, help="models/NAME.onnx")
    parser.add_argument("--name", default=None)
    parser.add_argument("--metrics", default=None, help="metrics.json to embed as headline")
    parser.add_argument(
        "--frame", default=None, help="a shared network's weights for another frame (its geometry)"
    )
    parser.add_argument(
        "--alert-levels",
        default=None,
        help="the alert levels chosen on the validation flights (python -m training.alertlevels "
        "--out FILE) to write into the card",
    )
    args = parser.parse_args(list(argv))
    metrics = _json_file(args.metrics, "metrics") if args.metrics else None
    levels = _json_file(args.alert_levels, "alert levels") if args.alert_levels else None
    if levels is not None and not isinstance(levels.get("alert_levels"), dict):
        raise FdiError(f"alert levels file {args.alert_levels}: no 'alert_levels' object")
    path = export_run(
        args.run,
        args.out,
        args.name,
        metrics,
        args.frame,
        levels["alert_levels"] if levels is not None else None,
    )
    print(f"{path} ({path.stat().st_size / 1024:.0f} kB) + {path.with_suffix('.json').name}")
    return 0
