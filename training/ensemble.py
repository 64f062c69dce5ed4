"""``fdi-train ensemble RUN... --out RUN``: average finished runs inside one network.

The members must share the data, the split and the normalisation (the same config with different
``init_seed``). The result is an ordinary run folder (``ckpt.pt`` with ``arch: ensemble``, its
interval gain fitted again on the validation flights, the first member's ridge baseline), so
``fdi-train export`` turns it into one ONNX file with the single model's input and outputs.
Prints the validation scores of each member and of the ensemble (the evidence for the choice;
the test flights are not touched).

``--members K`` keeps K of the runs: of every K of them, the ones whose average has the lowest
validation MSE (a smaller ensemble for a latency budget, chosen on validation flights only; the
MSE of every combination is in ``ensemble.json``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import shutil
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import yaml

from monitor.errors import FdiError
from training.dataset import build_dataset
from training.model import build_model
from training.train import (
    Run,
    airframe_calibrations,
    flight_baselines,
    interval_gain,
    load_run,
    load_windows,
    predict_torch,
    test_split,
    with_flight_baseline,
)

log = logging.getLogger(__name__)

SAME = ("norm_offset", "norm_scale", "split")


def val_scores(pred: npt.NDArray[Any], y: npt.NDArray[Any], output_scale: float) -> dict[str, Any]:
    """Validation MSE (output units) and accuracy within 1 point (severity units)."""
    err_pt = np.abs(pred * output_scale - y * output_scale) * 100.0
    ok = err_pt <= 1.0
    return {
        "val_mse": float(np.mean((pred - y) ** 2)),
        "per_rotor_acc_1pt": [round(float(v), 3) for v in 100.0 * ok.mean(axis=0)],
        "all_rotors_acc_1pt": round(float(100.0 * ok.all(axis=1).mean()), 3),
    }


def build_ensemble(
    runs: Sequence[str | Path], out: str | Path, keep: int | None = None
) -> dict[str, Any]:
    """Write the ensemble run ``out`` from the finished runs (``keep`` of them: module doc);
    returns the validation scores."""
    loaded = load_members(runs)
    if keep is not None and not 2 <= keep <= len(loaded):
        raise FdiError(f"--members {keep}: between 2 and the {len(loaded)} runs given")
    first = loaded[0]
    zva, yva = validation_windows(first)
    cfg = first.cfg
    scores: dict[str, Any] = {"n_val_windows": int(yva.shape[0]), "members": {}}
    preds = []
    for r in loaded:
        m, _ = predict_torch(r.model, zva)
        preds.append(m)
        scores["members"][str(r.path)] = val_scores(m, yva, cfg.output_scale)
    if keep is not None:
        loaded, scores["choice"] = choose_members(loaded, preds, yva, keep)
    members = [{"arch": r.arch, "args": r.args} for r in loaded]
    model = build_model("ensemble", {"members": members})
    for m, r in zip(model.members, loaded, strict=True):  # type: ignore[attr-defined]
        m.load_state_dict(r.model.state_dict())
    model.eval()
    mva, lva = predict_torch(model, zva)
    scores["ensemble"] = val_scores(mva, yva, cfg.output_scale)
    gain = interval_gain(mva - yva, np.exp(0.5 * lva.astype(np.float64)))
    scores["interval_gain"] = gain
    write_ensemble(Path(out), model, members, loaded, gain, scores)
    log.info("ensemble of %d runs -> %s (interval gain %.3f)", len(loaded), out, gain)
    return scores


def choose_members(
    loaded: Sequence[Run], preds: Sequence[npt.NDArray[Any]], y: npt.NDArray[Any], keep: int
) -> tuple[list[Run], dict[str, Any]]:
    """The ``keep`` runs whose averaged validation predictions ``preds`` have the lowest MSE
    against ``y``, and the MSE of every combination."""
    combos = {
        c: float(np.mean((np.mean([preds[i] for i in c], axis=0) - y) ** 2))
        for c in itertools.combinations(range(len(loaded)), keep)
    }
    best = min(combos, key=combos.__getitem__)

    def name(c: tuple[int, ...]) -> str:
        return " + ".join(loaded[i].path.name for i in c)

    choice = {
        "keep": keep,
        "of": len(loaded),
        "kept": [str(loaded[i].path) for i in best],
        "val_mse": {name(c): round(v, 8) for c, v in combos.items()},
    }
    log.info("kept %s (validation MSE %.6f)", name(best), combos[best])
    return [loaded[i] for i in best], choice


def load_members(runs: Sequence[str | Path]) -> list[Run]:
    """The finished runs, refused unless they are single networks of one data, split and
    normalisation."""
    if len(runs) < 2:
        raise FdiError("an ensemble needs at least two runs")
    loaded = [load_run(r) for r in runs]
    first = loaded[0]
    for r in loaded[1:]:
        for key in SAME:
            if getattr(first, key) != getattr(r, key):
                raise FdiError(f"runs {first.path} and {r.path} differ in {key}: not one ensemble")
        if r.data_meta.get("manifest_hash") != first.data_meta.get("manifest_hash"):
            raise FdiError(f"runs {first.path} and {r.path} were trained on different data")
        if r.arch == "ensemble" or first.arch == "ensemble":
            raise FdiError("an ensemble member must be a single network")
    return loaded


def validation_windows(first: Run) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The runs' validation windows (steady ones, calibrated and normalised as in training)
    and their targets in output units, from the runs' data (refused if it changed)."""
    cfg, dm = first.cfg, first.data_meta
    ds = build_dataset(
        dm["data_dir"], None, cfg.rate_hz, cfg.window, cfg.stride, rotor_channel=cfg.rotor_channel
    )
    if ds.meta.get("manifest_hash") != dm.get("manifest_hash"):
        raise FdiError(f"{dm['data_dir']} changed since the runs were trained")
    split = test_split(ds, first.split)
    val_idx = split.val[~ds.transition[split.val]]
    names = ds.feature_names
    rotor_index = [names.index(f"rotor{i + 1}") for i in range(int(dm["rotor_count"]))]
    cals = airframe_calibrations(ds) if cfg.calibrate_airframes else {}
    fcals = (
        flight_baselines(ds, rotor_index, cfg.baseline_steady_states)
        if cfg.calibrate_flights
        else None
    )
    val_idx = with_flight_baseline(ds, val_idx, fcals)
    off = np.asarray(first.norm_offset, np.float32)
    inv = (1.0 / np.asarray(first.norm_scale)).astype(np.float32)
    zva = (load_windows(ds, val_idx, cals, rotor_index, fcals) - off) * inv
    return zva, ds.y[val_idx] / cfg.output_scale


def write_ensemble(
    out: Path,
    model: torch.nn.Module,
    members: list[dict[str, Any]],
    loaded: list[Run],
    gain: float,
    scores: dict[str, Any],
) -> None:
    """The ensemble's run folder: ``ckpt.pt``, the first member's ridge baseline, the config
    and the validation scores."""
    first = loaded[0]
    cfg = first.cfg
    out.mkdir(parents=True, exist_ok=True)
    ck0 = torch.load(first.path / "ckpt.pt", map_location="cpu", weights_only=False)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save(
        {
            "arch": "ensemble",
            "args": {"members": members},
            "config": asdict(cfg),
            "model": state,
            "best_model": state,
            "epoch": 0,
            "history": [],
            "norm_offset": first.norm_offset,
            "norm_scale": first.norm_scale,
            "data_meta": first.data_meta,
            "split": first.split,
            "interval_gain": gain,
            "baseline_share": first.baseline_share,
            "airframe_calibrations": ck0.get("airframe_calibrations", {}),
            "members": [str(r.path) for r in loaded],
            "seen_flights": first.seen_flights,
        },
        out / "ckpt.pt",
    )
    if (first.path / "baseline.json").is_file():
        shutil.copyfile(first.path / "baseline.json", out / "baseline.json")
    (out / "config.yaml").write_text(yaml.safe_dump(asdict(cfg), sort_keys=False))
    (out / "ensemble.json").write_text(json.dumps(scores, indent=1))


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train ensemble", description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", help="finished run folders (same config and split)")
    parser.add_argument("--out", required=True, help="the ensemble's run folder")
    parser.add_argument(
        "--members",
        type=int,
        default=None,
        metavar="K",
        help="keep the K runs whose average has the lowest validation MSE",
    )
    args = parser.parse_args(list(argv))
    scores = build_ensemble(args.runs, args.out, args.members)
    for name, s in [*scores["members"].items(), ("ensemble", scores["ensemble"])]:
        print(
            f"{name}: val MSE {s['val_mse']:.6f}, all rotors {s['all_rotors_acc_1pt']:.2f} %, "
            f"per rotor {s['per_rotor_acc_1pt']}"
        )
    if "choice" in scores:
        print(f"kept {', '.join(scores['choice']['kept'])} of {scores['choice']['of']} runs")
    return 0
