"""``fdi-train response --model M.onnx --data DIR --calibration DIR [--write]``: fit a model's
damage-response correction on calibrated airframes that are not the test airframes.

The baseline calibration (``monitor.model.calibrate``) maps a vehicle's healthy rotor shares onto the
model's training airframe, but not how the vehicle responds to damage. On unseen airframes the
damaged rotor's estimate is off by a fraction of the severity that repeats for each (airframe,
rotor) and follows that rotor's calibrated log share: a rotor that runs above its share (the CG
is near it, or its propeller is weaker) gains less share per point of damage than the training
airframe's rotors, and the model reads too little; one below its share reads too much
(docs/evaluation.md, protocol (f)). ``Model.predict`` divides by
``1 + response_slope * log(share_r / baseline_share_r)``; this command fits ``response_slope``.

The fit: every steady window of every faulty flight (one fault of at least ``MIN_SEVERITY``) in
``DIR``, the damaged rotor only, predicted with the vehicle's calibration and no correction; the
slope on a grid that minimises the mean absolute error, capped at ``ERROR_CAP`` (so a flight the
model misreads for another reason cannot pull the slope). It needs at least ``MIN_AIRFRAMES``
airframes. ``--write`` stores the slope in the model's metadata (embedded and sidecar) with what it
was fitted on (``training.response_fit``: data folder, airframes, windows, accuracy before and
after), so ``fdi-train evaluate`` can say when a test airframe was one of them.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import FdiError
from monitor.model.infer import Model, response_factor
from training.dataset import list_flights, manifest_hash, pipeline_cfg, window_labels
from training.evaluate import calibration_for, load_calibrations

log = logging.getLogger(__name__)

MIN_SEVERITY = 0.03  # faults smaller than this say little about the response
MIN_LABEL = 0.02  # damaged-rotor windows scored (after the onset)
ERROR_CAP = 0.02  # 2 points: the most one window adds to the objective
MIN_AIRFRAMES = 2
SLOPE_GRID = np.round(np.arange(-6.0, 6.0001, 0.01), 2)


@dataclass(frozen=True)
class ResponseFit:
    """The fitted slope and what it was fitted on."""

    slope: float
    data: str
    data_manifest_hash: str
    airframes: tuple[str, ...]
    n_flights: int
    n_windows: int
    acc_1pt_before: float  # % of the damaged rotor's windows within 1 point, slope 0
    acc_1pt_after: float
    mae_pt_before: float
    mae_pt_after: float

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["airframes"] = list(self.airframes)
        return d


@dataclass
class DamagedWindows:
    """The damaged rotor's windows: prediction without correction, truth, log share."""

    pred: npt.NDArray[np.float64]
    true: npt.NDArray[np.float64]
    rel: npt.NDArray[np.float64]  # log(share_r / baseline_share_r) of the damaged rotor
    n_flights: int
    airframes: tuple[str, ...]


def collect(model: Model, data_dir: str | Path, calibration: str) -> DamagedWindows:
    """Predict every faulty flight of ``data_dir`` with its airframe's calibration (no
    correction) and keep the damaged rotor's steady windows."""
    from monitor.pipeline.window import log_windows

    cals = load_calibrations(calibration)
    if cals is None:
        raise FdiError("a response fit needs calibrations")
    raw = Model(model.session, replace(model.meta, response_slope=0.0), model.path)
    meta = raw.meta
    ref = np.asarray(meta.baseline_share or [1.0] * meta.rotor_count, dtype=np.float64)
    channel = "pwm" if meta.rotor_channel == "pwm" else "auto"
    cfg = pipeline_cfg(meta.rate_hz, meta.window, 1, channel)
    pred: list[npt.NDArray[np.float64]] = []
    true: list[npt.NDArray[np.float64]] = []
    rel: list[npt.NDArray[np.float64]] = []
    airframes: set[str] = set()
    n_flights = 0
    for lab in list_flights(data_dir):
        faults = [f for f in lab.faults if float(f["severity"]) > 0]
        if len(faults) != 1 or float(faults[0]["severity"]) < MIN_SEVERITY:
            continue
        r = int(faults[0]["rotor"]) - 1
        try:
            tl, w = log_windows(lab.log_path, cfg)
        except FdiError as exc:
            log.warning("%s skipped: %s", lab.name, exc)
            continue
        if len(w) == 0:
            continue
        cal = calibration_for(cals, lab)
        assert cal is not None
        raw.check_compatible(str(tl.frame.name), str(tl.rotor_channel), tl.rate_hz)
        y, _, transition = window_labels(lab, np.asarray(w.t_end_s, np.float64), cfg)
        keep = ~transition & (y[:, r] >= MIN_LABEL)
        if not keep.any():
            continue
        p = raw.predict(w.x[keep], calibration=cal).severity[:, r]
        pred.append(p.astype(np.float64))
        true.append(y[keep, r].astype(np.float64))
        rel.append(np.full(p.shape[0], np.log(cal.share[r] / ref[r])))
        airframes.add(lab.airframe)
        n_flights += 1
    if not pred:
        raise FdiError(f"{data_dir}: no faulty flight of severity >= {MIN_SEVERITY} to fit on")
    return DamagedWindows(
        np.concatenate(pred),
        np.concatenate(true),
        np.concatenate(rel),
        n_flights,
        tuple(sorted(airframes)),
    )


def corrected(w: DamagedWindows, slope: float) -> npt.NDArray[np.float64]:
    """The damaged rotor's predictions as ``Model.predict`` corrects them with ``slope``."""
    out: npt.NDArray[np.float64] = np.clip(w.pred / response_factor(slope, w.rel), 0.0, 1.0)
    return out


def fit_slope(w: DamagedWindows) -> float:
    """The grid slope with the least capped mean absolute error (ties: the smallest |slope|)."""
    best, best_cost = 0.0, np.inf
    for s in sorted(SLOPE_GRID, key=abs):
        cost = float(np.mean(np.minimum(np.abs(corrected(w, float(s)) - w.true), ERROR_CAP)))
        if cost < best_cost - 1e-12:
            best, best_cost = float(s), cost
    return best


def fit_response(model: Model, data_dir: str | Path, calibration: str) -> ResponseFit:
    w = collect(model, data_dir, calibration)
    if len(w.airframes) < MIN_AIRFRAMES:
        raise FdiError(
            f"{data_dir}: faulty flights of {len(w.airframes)} airframe(s); a response fit needs "
            f"at least {MIN_AIRFRAMES}"
        )
    slope = fit_slope(w)

    def acc(p: npt.NDArray[np.float64]) -> float:
        return round(float(100.0 * np.mean(np.abs(p - w.true) <= 0.01 + 1e-9)), 3)

    def mae(p: npt.NDArray[np.float64]) -> float:
        return round(float(100.0 * np.mean(np.abs(p - w.true))), 4)

    after = corrected(w, slope)
    return ResponseFit(
        slope=slope,
        data=str(data_dir),
        data_manifest_hash=manifest_hash(data_dir),
        airframes=w.airframes,
        n_flights=w.n_flights,
        n_windows=int(w.true.shape[0]),
        acc_1pt_before=acc(w.pred),
        acc_1pt_after=acc(after),
        mae_pt_before=mae(w.pred),
        mae_pt_after=mae(after),
    )


def write_response(model_path: str | Path, fit: ResponseFit) -> Path:
    """Store ``fit`` in the model file's metadata (embedded and sidecar); the graph is kept."""
    import onnx

    from training.onnx_meta import save_onnx

    p = Path(model_path)
    meta = Model.load(p).meta
    training = dict(meta.training)
    training["response_fit"] = fit.to_dict()
    proto = onnx.load(str(p))
    return save_onnx(proto, replace(meta, response_slope=fit.slope, training=training), p)


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fdi-train response",
        description="Fit a model's damage-response correction on calibrated airframes "
        "(not the test airframes).",
    )
    parser.add_argument("--model", required=True, help="exported model (.onnx)")
    parser.add_argument("--data", required=True, help="faulty flights of several airframes")
    parser.add_argument(
        "--calibration",
        required=True,
        help="a folder of <airframe id>.yaml (fdi-monitor calibrate)",
    )
    parser.add_argument("--write", action="store_true", help="store the slope in the model")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(list(argv))
    model = Model.load(args.model, threads=args.threads)
    fit = fit_response(model, args.data, args.calibration)
    print(json.dumps(fit.to_dict(), indent=1))
    if args.write:
        print(f"{write_response(args.model, fit)}: response_slope {fit.slope:+.2f}")
    return 0
