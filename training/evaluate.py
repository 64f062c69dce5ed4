"""``fdi-train evaluate --model models/NAME.onnx --data DIR --out REPORT [--calibration FILE|DIR]
[--baseline RUN/baseline.json]``: honest scores of an exported model, through ``monitor.model.infer``.

Which flights: when ``DIR`` is the model's own training data (same manifest hash), only the
held-out test flights the model recorded (``training.split``); otherwise every flight in ``DIR``.
With the paper's random split, accuracy is scored on the random test windows (``split: random``)
and the alert figures on every flight (not held out: said in the report).

Each flight is windowed at stride 1 (the daemon evaluates every state) through the monitor's batch
path, its estimates averaged over the daemon's ``decision.smooth_s`` (``smooth_series``, the
daemon's own filter; ``--smooth-s 0`` scores each window alone), and scored: steady windows for
accuracy and isolation, transition windows by detection delay, and the daemon's own alert rule
(``monitor.decision.run_alert_rule``) on the whole series for false alarms (healthy flights) and
detection delay (mid-flight onsets of severity >= 0.05). The ridge baseline's estimates are
averaged alike. With the random split the windows are no sequence: scored one by one.

Writes ``metrics.json`` (exactly ``METRIC_KEYS``), ``baseline_metrics.json`` (the ridge baseline,
when given), ``report.md`` and PNG plots.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.decision import DecisionConfig, run_alert_rule, smooth_series
from monitor.errors import ConfigError, FdiError, ModelError
from monitor.model.baseline import ABANDONED, BaselineConfig, InFlightBaseline, flight_published
from monitor.model.calibrate import Calibration
from monitor.model.infer import Model, ShippedModels
from monitor.pipeline.frames import frame_by_name
from training.baseline import Ridge
from training.dataset import (
    FlightLabel,
    build_dataset,
    frame_name,
    list_flights,
    manifest_hash,
    pipeline_cfg,
    window_labels,
)
from training.splits import make_split

log = logging.getLogger(__name__)

METRIC_KEYS = (
    "n_flights", "n_windows", "split", "per_rotor_acc_1pt", "all_rotors_acc_1pt",
    "per_rotor_mae_pt", "isolation_acc", "isolation_confusion", "healthy_false_alarm_per_hour",
    "detection_delay_s", "interval_coverage_90",
)  # fmt: skip
ISOLATION_MIN = 0.05
SEVERITY_EDGES = (0.0, 0.005, 0.02, 0.05, 0.075, 0.10, 0.125, 0.15, 0.20, 0.25, 0.31)


@dataclass
class Scores:
    """Per-window arrays of one evaluation (steady and transition windows)."""

    y: list[npt.NDArray[np.float32]] = field(default_factory=list)
    pred: list[npt.NDArray[np.float32]] = field(default_factory=list)
    lo: list[npt.NDArray[np.float32]] = field(default_factory=list)
    hi: list[npt.NDArray[np.float32]] = field(default_factory=list)
    base: list[npt.NDArray[np.float32]] = field(default_factory=list)
    steady: list[npt.NDArray[np.bool_]] = field(default_factory=list)
    flight: list[npt.NDArray[np.int32]] = field(default_factory=list)

    def cat(self, name: str) -> npt.NDArray[Any]:
        parts = getattr(self, name)
        return np.concatenate(parts) if parts else np.zeros((0,))


def accuracy_metrics(
    y: npt.NDArray[np.floating[Any]],
    pred: npt.NDArray[np.floating[Any]],
    threshold: float = ISOLATION_MIN,
) -> dict[str, Any]:
    """Accuracy, MAE and isolation over steady windows (fractions in, percent out)."""
    r = y.shape[1] if y.ndim == 2 else 0
    if y.shape[0] == 0:
        return {"per_rotor_acc_1pt": [None] * r, "all_rotors_acc_1pt": None,
                "per_rotor_mae_pt": [None] * r, "isolation_acc": None,
                "isolation_confusion": [[0] * (r + 1) for _ in range(r + 1)]}  # fmt: skip
    err_pt = 100.0 * np.abs(pred - y)
    within, single, iso_ok = _hits(y, pred, threshold)
    true_cls = np.where(y.max(axis=1) >= threshold, np.argmax(y, axis=1) + 1, 0)
    pred_cls = np.where(pred.max(axis=1) >= threshold, np.argmax(pred, axis=1) + 1, 0)
    conf = np.zeros((r + 1, r + 1), dtype=np.int64)
    np.add.at(conf, (true_cls, pred_cls), 1)
    iso = float(100.0 * iso_ok.sum() / single.sum()) if single.any() else None
    return {
        "per_rotor_acc_1pt": [round(float(v), 3) for v in 100.0 * within.mean(axis=0)],
        "all_rotors_acc_1pt": round(float(100.0 * within.all(axis=1).mean()), 3),
        "per_rotor_mae_pt": [round(float(v), 4) for v in err_pt.mean(axis=0)],
        "isolation_acc": None if iso is None else round(iso, 3),
        "isolation_confusion": conf.tolist(),
    }


def within_1pt(err_pt: npt.NDArray[Any]) -> npt.NDArray[np.bool_]:
    """The accuracy figures' test: an error (in points) within 1 point."""
    return np.abs(err_pt) <= 1.0 + 1e-9


def _hits(
    y: npt.NDArray[np.floating[Any]], pred: npt.NDArray[np.floating[Any]], threshold: float
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Per window: each rotor within 1 point (W, R); exactly one rotor at ``threshold`` or more
    (W,); and that rotor predicted the most damaged (W,)."""
    within = within_1pt(100.0 * (pred - y))
    single = (y >= threshold).sum(axis=1) == 1
    iso_ok = single & (np.argmax(pred, axis=1) == np.argmax(y, axis=1))
    return within, single, iso_ok


def flight_bootstrap(
    y: npt.NDArray[np.floating[Any]],
    pred: npt.NDArray[np.floating[Any]],
    flight: npt.NDArray[np.integer[Any]],
    resamples: int = 2000,
    level: float = 0.95,
    seed: int = 0,
    threshold: float = ISOLATION_MIN,
) -> dict[str, Any] | None:
    """Percentile intervals of the accuracy figures over the scored flights drawn with
    replacement. A flight's windows share its payload, CG shift, wind and fault, so they are not
    independent samples; the flights are: this is the spread a new set of as many flights would
    show (steady windows in, percent out; ``None`` with fewer than two flights)."""
    ids, inv = np.unique(flight, return_inverse=True)
    n_f = ids.size
    if n_f < 2 or y.shape[0] == 0:
        return None
    within, single, iso_ok = _hits(y, pred, threshold)
    r = y.shape[1]
    windows = np.bincount(inv, minlength=n_f).astype(np.float64)  # (F,)
    hits = np.zeros((n_f, r))
    np.add.at(hits, inv, within)
    all_hits = np.bincount(inv, weights=within.all(axis=1), minlength=n_f)
    iso_n = np.bincount(inv, weights=single, minlength=n_f)
    iso_hits = np.bincount(inv, weights=iso_ok, minlength=n_f)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_f, size=(resamples, n_f))
    counts = np.stack([np.bincount(d, minlength=n_f) for d in draws]).astype(np.float64)
    tot = counts @ windows  # (B,)
    q = [(1.0 - level) / 2.0, (1.0 + level) / 2.0]

    def band(num: npt.NDArray[np.float64], den: npt.NDArray[np.float64]) -> list[Any]:
        ok = (den > 0).reshape(den.shape[0], -1)[:, 0]  # draws with any such window
        vals = 100.0 * num[ok] / den[ok]
        return [round(float(v), 3) for v in np.quantile(vals, q, axis=0).T.reshape(-1)]

    per_rotor = band(counts @ hits, tot[:, None])
    return {
        "level": level,
        "resamples": resamples,
        "flights": int(n_f),
        "per_rotor_acc_1pt": [per_rotor[2 * k : 2 * k + 2] for k in range(r)],
        "all_rotors_acc_1pt": band(counts @ all_hits, tot),
        "isolation_acc": band(counts @ iso_hits, counts @ iso_n) if iso_n.sum() > 0 else None,
    }


def coverage(y: npt.NDArray[Any], lo: npt.NDArray[Any], hi: npt.NDArray[Any]) -> float | None:
    if y.size == 0:
        return None
    return round(float(100.0 * np.mean((lo <= y + 1e-9) & (y <= hi + 1e-9))), 3)


def load_calibrations(spec: str | None) -> dict[str, Calibration] | Calibration | None:
    """A file (one vehicle) or a folder of ``<airframe id>.yaml`` (one per airframe)."""
    if spec is None:
        return None
    p = Path(spec)
    if p.is_dir():
        cals = {f.stem: Calibration.load(f) for f in sorted(p.glob("*.yaml"))}
        if not cals:
            raise ConfigError(f"calibration folder {p} holds no .yaml file")
        return cals
    return Calibration.load(p)


def calibration_for(
    cals: dict[str, Calibration] | Calibration | None, lab: FlightLabel
) -> Calibration | None:
    if cals is None or isinstance(cals, Calibration):
        return cals
    cal = cals.get(lab.airframe)
    if cal is None:
        raise ConfigError(f"no calibration for airframe {lab.airframe!r} of flight {lab.name}")
    return cal


def select_flights(
    model: Model, data_dir: Path, labels: list[FlightLabel]
) -> tuple[list[FlightLabel], str, bool]:
    """(flights to score, split kind, held_out). The model's own data (its manifest hash): its
    test flights. Other data holding some of them by name (a regenerated or re-merged copy of
    its data, whose manifest differs): those test flights only, with a warning, since the other
    flights of such a folder may be the ones it trained on. Else every flight (unseen data)."""
    split = dict(dict(model.meta.training).get("split") or {})
    kind = str(split.get("kind", "flight"))
    test = set(split.get("test_flights") or [])
    same = bool(model.meta.data_manifest_hash) and model.meta.data_manifest_hash == manifest_hash(
        data_dir
    )
    if same and kind == "random":
        return labels, "random", False
    # (a random split's "test flights" are every flight with a test window: no held-out flight)
    known = [lab for lab in labels if lab.name in test] if kind != "random" else []
    if known:
        if not same:
            log.warning(
                "%s is not the model's data (manifest %s, the model's %s) but holds %d of its "
                "%d test flights: scoring those only (its other flights may have been trained on)",
                data_dir, manifest_hash(data_dir), model.meta.data_manifest_hash, len(known),
                len(test),
            )  # fmt: skip
        return known, "flight", True
    if same:
        raise FdiError(f"{data_dir} is the model's training data but none of its test flights")
    return labels, "flight", True


def evaluate(
    model_path: str | Path,
    data_dir: str | Path,
    out_dir: str | Path,
    calibration: str | None = None,
    baseline: str | Path | None = None,
    decision: DecisionConfig | None = None,
    threads: int = 2,
    plots: bool = True,
    response: bool = True,
    in_flight_baseline: BaselineConfig | None = None,
    in_flight_model: str | Path | None = "auto",
) -> dict[str, Any]:
    """Score ``model_path`` on the held-out flights of ``data_dir`` as the daemon would judge them
    (its smoothing, its alert rule, ``in_flight_baseline`` when enabled); write the report."""
    from monitor.pipeline.window import log_windows

    d, out = Path(data_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = Model.load(model_path, threads=threads)
    if not response:  # the calibrated figures without the damage-response correction
        model.meta = replace(model.meta, response_slope=0.0)
    meta = model.meta
    in_flight_model_arg = in_flight_model
    if meta.after_in_flight_baseline:
        raise ModelError(
            f"{model_path} judges windows calibrated by the in-flight baseline only: give it as "
            "--in-flight-model beside the model it follows, with --in-flight-baseline"
        )
    if in_flight_model == "auto":  # as the daemon: the one beside the model, if any
        try:
            found = ShippedModels("", str(Path(model_path).parent)).in_flight(
                frame_by_name(meta.frame),
                meta.rotor_channel,  # type: ignore[arg-type]
            )
        except FdiError:  # a frame the monitor does not serve: check_compatible says so
            found = None
        in_flight_model = found.path if found is not None else None
    after = Model.load(in_flight_model, threads=threads) if in_flight_model else None
    if after is not None and not after.meta.after_in_flight_baseline:
        raise ModelError(f"{in_flight_model} was not trained for after the in-flight baseline")
    ridge = Ridge.load(baseline) if baseline else None
    cals = load_calibrations(calibration)
    decision = decision or DecisionConfig()
    labels = list_flights(d)
    flights, split_kind, held_out = select_flights(model, d, labels)
    # As the daemon: ESC RPM where the log has it (an RPM model refuses a log without); a motor
    # output model reads motor outputs even where RPM exists.
    channel = "pwm" if meta.rotor_channel == "pwm" else "auto"
    cfg = pipeline_cfg(meta.rate_hz, meta.window, 1, channel)
    s = Scores()
    false_alarms, healthy_s, healthy_flights_alerting = 0, 0.0, []
    delays: list[float] = []
    missed: list[str] = []
    wrong_rotor: list[str] = []
    pre_onset: list[str] = []
    used: list[FlightLabel] = []
    # as the daemon: by default a motor-output model's flights learn one (monitor.model.baseline)
    ifb_cfg = in_flight_baseline if in_flight_baseline is not None else BaselineConfig()
    # the paper's random split scores windows one by one: no flight to learn a baseline in
    ifb = ifb_cfg if ifb_cfg.active(meta.rotor_channel) and split_kind != "random" else None
    if after is not None and ifb is None:
        if in_flight_model_arg not in (None, "auto"):
            raise ConfigError(
                "an in-flight model needs the in-flight baseline (--in-flight-baseline on)"
            )
        after = None
    # per flight: seconds after its first window the baseline was learnt
    ifb_ready: list[float] = []
    ifb_abandoned: list[str] = []
    ifb_none: list[str] = []
    for k, lab in enumerate(flights):
        try:
            tl, w = log_windows(lab.log_path, cfg)
        except FdiError as exc:
            log.warning("%s skipped: %s", lab.name, exc)
            continue
        for m in (model, after) if after is not None else (model,):
            m.check_compatible(
                frame_name(tl.frame), str(tl.rotor_channel), tl.rate_hz, tl.feature_names
            )
        if len(w) == 0:
            log.warning("%s: no window", lab.name)
            continue
        cal = calibration_for(cals, lab)
        t_end = np.asarray(w.t_end_s, np.float64)
        y, _, transition = window_labels(lab, t_end, cfg)
        if ifb is None:
            pr = model.predict(w.x, calibration=cal)
            # what the daemon publishes: the estimates averaged over decision.smooth_s
            published = smooth_series(decision.smooth_s, t_end, pr.severity, pr.lo, pr.hi)
        else:  # the daemon's rule with the flight's own baseline (monitor.model.baseline)
            bl = InFlightBaseline(ifb, meta.frame, meta.rotor_channel, list(tl.feature_names),
                                  list(meta.rotor_index), meta.rate_hz,
                                  cal.pwm_min_us if cal is not None else tl.pwm_min_us)  # fmt: skip
            published = flight_published(model, w.x, t_end, decision.smooth_s, cal, bl, after)
            if bl.ready_t_s is not None:
                ifb_ready.append(bl.ready_t_s - float(t_end[0]))
            elif bl.state == ABANDONED:
                ifb_abandoned.append(lab.name)
            else:
                ifb_none.append(lab.name)
        s.y.append(y)
        s.pred.append(published[0])
        s.lo.append(published[1])
        s.hi.append(published[2])
        s.steady.append(~transition)
        s.flight.append(np.full(len(y), k, np.int32))
        if ridge is not None:
            xb = (
                w.x
                if cal is None
                else cal.apply(w.x, meta.rotor_index, meta.baseline_share or None)
            )
            if ifb is not None and bl.calibration is not None:  # as the model: calibrated after it
                later = t_end > float(bl.ready_t_s or 0.0)
                xb[later] = bl.calibration.apply(w.x[later], meta.rotor_index)
            s.base.append(smooth_series(decision.smooth_s, t_end, ridge.predict(xb))[0])
        used.append(lab)
        series = run_alert_rule(decision, t_end, published[0])
        alerts = [a for a in series.alerts if a.old.value == 0]
        dur_s = float(t_end[-1] - t_end[0]) + 1.0 / meta.rate_hz
        if lab.healthy:
            false_alarms += len(alerts)
            healthy_s += dur_s
            if alerts:
                healthy_flights_alerting.append(lab.name)
            continue
        for f in lab.faults:
            onset, sev, rotor = (
                float(f.get("onset_s") or 0.0),
                float(f["severity"]),
                int(f["rotor"]),
            )
            if any(a.t_s < onset for a in alerts):
                pre_onset.append(lab.name)
            if onset <= 0.0 or sev < ISOLATION_MIN or onset < t_end[0]:
                continue
            hit = [a.t_s for a in alerts if a.rotor == rotor and a.t_s >= onset]
            other = [a for a in alerts if a.rotor != rotor and a.t_s >= onset]
            if other:
                wrong_rotor.append(lab.name)
            if hit:
                delays.append(hit[0] - onset)
            else:
                missed.append(f"{lab.name} (rotor {rotor}, {100 * sev:.1f} %)")
    if not used:
        raise FdiError(f"no flight of {d} could be scored")
    y, pred, lo, hi = s.cat("y"), s.cat("pred"), s.cat("lo"), s.cat("hi")
    steady = s.cat("steady").astype(bool)
    base = s.cat("base") if ridge is not None else None
    n_windows = int(steady.sum())
    # the scored windows' flights (names, CG shifts), for the per-flight figures
    flight_of, scored = s.cat("flight"), list(used)
    if split_kind == "random":
        ds = build_dataset(d, None, meta.rate_hz, meta.window, int(model.meta.training.get("stride", 10)),
                           rotor_channel=meta.rotor_channel)  # fmt: skip
        sp = dict(model.meta.training["split"])
        split = make_split(
            ds, "random", int(sp["seed"]), float(sp["val_frac"]), float(sp["test_frac"])
        )
        idx = split.test[~ds.transition[split.test]]
        xt = np.asarray(ds.x[idx], np.float32)
        prt = model.predict(xt)
        y, pred, lo, hi = ds.y[idx], prt.severity, prt.lo, prt.hi
        steady = np.ones(len(idx), bool)
        base = ridge.predict(xt) if ridge is not None else None
        n_windows = int(len(idx))
        by_name = {lab.name: lab for lab in labels}
        flight_of, scored = ds.flight[idx], [by_name[f["name"]] for f in ds.flights]
    acc = accuracy_metrics(y[steady], pred[steady])
    hours = healthy_s / 3600.0
    metrics: dict[str, Any] = {
        "n_flights": len(used),
        "n_windows": n_windows,
        "split": split_kind,
        **acc,
        "healthy_false_alarm_per_hour": round(false_alarms / hours, 3) if hours > 0 else None,
        "detection_delay_s": {
            "median": round(float(np.median(delays)), 2) if delays else None,
            "p90": round(float(np.quantile(delays, 0.9)), 2) if delays else None,
        },
        "interval_coverage_90": coverage(y[steady], lo[steady], hi[steady]),
    }
    assert tuple(metrics) == METRIC_KEYS
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    extra = {
        "model": str(model_path),
        "data": str(d),
        "held_out": held_out,
        "calibration": calibration,
        "healthy_flights": sum(lab.healthy for lab in used),
        "healthy_hours": round(hours, 4),
        "false_alarms": false_alarms,
        "healthy_flights_alerting": healthy_flights_alerting,
        "detections": len(delays),
        "missed": missed,
        "wrong_rotor_alerts": wrong_rotor,
        "pre_onset_alerts": sorted(set(pre_onset)),
        "delays_s": [round(v, 2) for v in delays],
        "by_severity": by_severity(y[steady], pred[steady]),
        "misses_by_flight": misses_by_flight(
            y[steady], pred[steady], flight_of[steady], [lab.name for lab in scored]
        ),
        "cg_confound": cg_confound(
            y[steady], pred[steady], flight_variation(scored)[flight_of[steady]], flight_of[steady]
        ),
        "coverage_faulty_rotors": coverage(
            y[steady][y[steady] >= 0.005],
            lo[steady][y[steady] >= 0.005],
            hi[steady][y[steady] >= 0.005],
        ),  # fmt: skip
        "decision": asdict(decision),
        # the random split's windows are no sequence: scored one by one, not averaged
        "smooth_s": 0.0 if split_kind == "random" else decision.smooth_s,
        "response_slope": meta.response_slope if cals is not None else 0.0,
        "in_flight_baseline": None
        if ifb is None
        else {
            **asdict(ifb),
            "after_model": str(in_flight_model) if in_flight_model else None,
            "flights_learnt": len(ifb_ready),
            "learnt_after_first_window_s": {
                "median": round(float(np.median(ifb_ready)), 2),
                "max": round(float(np.max(ifb_ready)), 2),
            }
            if ifb_ready
            else None,
            "abandoned": ifb_abandoned,
            "too_few_steady_states": ifb_none,
        },
        "response_fit_overlap": response_fit_overlap(meta, used) if cals is not None else [],
        # random split: windows of one flight on both sides, no flight to resample
        "flight_bootstrap": None
        if split_kind == "random"
        else flight_bootstrap(y[steady], pred[steady], s.cat("flight")[steady]),
    }
    base_metrics = None
    if base is not None:
        base_metrics = accuracy_metrics(y[steady], base[steady])
        (out / "baseline_metrics.json").write_text(json.dumps(base_metrics, indent=1))
    (out / "details.json").write_text(json.dumps(extra, indent=1, default=str))
    if plots:
        from training.plots import write_plots

        write_plots(out, y[steady], pred[steady], acc["isolation_confusion"], delays,
                    by_severity(y[steady], pred[steady]))  # fmt: skip
    (out / "report.md").write_text(report_md(meta.name, metrics, extra, base_metrics))
    return metrics


def response_fit_overlap(meta: Any, flights: Sequence[FlightLabel]) -> list[str]:
    """Scored airframes that the model's damage-response correction was fitted on (then the
    calibrated figures are not those of unseen airframes: logged as a warning)."""
    fit = dict(meta.training).get("response_fit") or {}
    both = sorted(set(fit.get("airframes") or []) & {lab.airframe for lab in flights})
    if both and meta.response_slope != 0.0:
        log.warning("the response correction was fitted on scored airframe(s) %s", ", ".join(both))
        return both
    return []


def misses_by_flight(
    y: npt.NDArray[Any], pred: npt.NDArray[Any], flight: npt.NDArray[Any], names: Sequence[str],
    top: int = 5,
) -> list[list[dict[str, Any]]]:  # fmt: skip
    """Per rotor, the ``top`` flights with the most steady windows more than 1 point off (how
    many, and the flight's true severity and mean error on that rotor): whether a rotor's misses
    are one flight or many."""
    off = ~_hits(y, pred, ISOLATION_MIN)[0]  # the accuracy figures' own test
    out: list[list[dict[str, Any]]] = []
    for r in range(y.shape[1]):
        counts = np.bincount(flight[off[:, r]], minlength=len(names))
        rows = []
        for k in np.argsort(-counts, kind="stable")[:top]:
            if counts[k] == 0:
                break
            sel = flight == k
            rows.append({"flight": names[k], "missed": int(counts[k]), "windows": int(sel.sum()),
                         "max_severity_pct": round(100.0 * float(y[sel, r].max()), 2),
                         "mean_error_pt": round(100.0 * float((pred[sel, r] - y[sel, r]).mean()), 3)})  # fmt: skip
        out.append(rows)
    return out


FLIGHT_VARIATION = ("cg_shift_m", "payload_scale", "rho_kgm3", "soc0", "battery_r_scale",
                    "noise_scale", "wind_mean_ned_mps")  # fmt: skip


def flight_variation(flights: Sequence[FlightLabel]) -> npt.NDArray[np.float64]:
    """Each flight's drawn variation from its label (``FLIGHT_VARIATION``, vectors spread: CG
    x, y, z in mm first, then payload, air density, charge, battery resistance, noise, mean
    wind N, E, D), NaN where a label has none (real logs)."""
    out = np.full((len(flights), 11), np.nan)
    for k, lab in enumerate(flights):
        fl = lab.raw.get("flight") or {}
        try:
            row = np.concatenate(
                [np.ravel(np.asarray(fl[key], np.float64)) for key in FLIGHT_VARIATION]
            )
        except (KeyError, TypeError, ValueError):
            continue
        if row.shape == (11,):
            out[k] = row
            out[k, :3] *= 1000.0
    return out


def cg_confound(
    y: npt.NDArray[Any],
    pred: npt.NDArray[Any],
    variation: npt.NDArray[Any],
    flight: npt.NDArray[Any],
    min_windows: int = 50,
    seed: int = 0,
    deals: int = 10,
) -> dict[str, Any] | None:
    """How much of the error each flight's drawn variation explains (simulated flights, whose
    labels hold it; ``variation (W, 11)`` as ``flight_variation``, None where a flight has
    none). Per group of steady windows by the faulty rotor (0: none), each rotor's error is
    fitted by least squares as linear in the horizontal CG shift (x, y and a constant):
    ``r2_by_rotor``, the share of its variance so explained, ``pt_per_mm`` and the all-rotors
    accuracy with the fit removed; then the same with every variation of the flight. An oracle
    (fitted on the scored windows, from what no model is given): an upper bound on what knowing
    the CG, or the whole flight's variation, would be worth, beside the same with only each
    group's mean error removed. A group holds few flights (a dozen or two), so a fit of many
    numbers per flight explains some error by chance: ``..._shuffled`` is the same fit with the
    flights' variations dealt to other flights of the group (``flight (W,)``; the mean of
    ``deals`` deals), the figure to compare with."""
    if y.shape[0] == 0 or not np.isfinite(variation).all():
        return None
    rng = np.random.default_rng(seed)
    err = 100.0 * (pred - y).astype(np.float64)
    true_cls = np.where(y.max(axis=1) >= 0.005, np.argmax(y, axis=1) + 1, 0)
    no_cg, no_var, no_bias = err.copy(), err.copy(), err.copy()
    cg_sh, var_sh = np.repeat(err[None], deals, axis=0), np.repeat(err[None], deals, axis=0)

    def acc(e: npt.NDArray[Any]) -> float:  # (W, R), or (deals, W, R): their mean
        return round(float(100.0 * within_1pt(e).all(axis=-1).mean()), 3)

    def fit(a: npt.NDArray[Any], e: npt.NDArray[Any]) -> tuple[npt.NDArray[Any], npt.NDArray[Any]]:
        a = np.c_[a, np.ones(len(a))]
        coef, *_ = np.linalg.lstsq(a, e, rcond=None)
        return e - a @ coef, coef

    def scaled(z: npt.NDArray[Any]) -> npt.NDArray[Any]:
        return (z - z.mean(axis=0)) / np.maximum(z.std(axis=0), 1e-9)  # a constant column: 0

    groups = []
    for c in range(y.shape[1] + 1):
        m = true_cls == c
        if m.sum() < min_windows:
            continue
        no_cg[m], coef = fit(variation[m, :2], err[m])
        no_var[m], _ = fit(scaled(variation[m]), err[m])
        ids, first, inverse = np.unique(flight[m], return_index=True, return_inverse=True)
        for d in range(deals):
            dealt = variation[m][first][rng.permutation(len(ids))][inverse]
            cg_sh[d, m], _ = fit(dealt[:, :2], err[m])
            var_sh[d, m], _ = fit(scaled(dealt), err[m])
        no_bias[m] = err[m] - err[m].mean(axis=0)
        var = err[m].var(axis=0)
        r2 = np.where(var > 1e-12, 1.0 - no_cg[m].var(axis=0) / np.maximum(var, 1e-12), 0.0)
        groups.append({
            "faulty_rotor": c, "windows": int(m.sum()), "flights": len(ids),
            "all_rotors_acc_1pt": acc(err[m]),
            "all_rotors_acc_1pt_cg_removed": acc(no_cg[m]),
            "all_rotors_acc_1pt_variation_removed": acc(no_var[m]),
            "all_rotors_acc_1pt_cg_removed_shuffled": acc(cg_sh[:, m]),
            "all_rotors_acc_1pt_variation_removed_shuffled": acc(var_sh[:, m]),
            "mean_error_pt": [round(float(v), 3) for v in err[m].mean(axis=0)],
            "r2_by_rotor": [round(float(v), 3) for v in r2],
            "pt_per_mm": [[round(float(v), 4) for v in row] for row in coef[:2].T],
        })  # fmt: skip
    return {"all_rotors_acc_1pt": acc(err), "all_rotors_acc_1pt_cg_removed": acc(no_cg),
            "all_rotors_acc_1pt_variation_removed": acc(no_var),
            "all_rotors_acc_1pt_cg_removed_shuffled": acc(cg_sh),
            "all_rotors_acc_1pt_variation_removed_shuffled": acc(var_sh),
            "all_rotors_acc_1pt_bias_removed": acc(no_bias), "groups": groups}  # fmt: skip


def by_severity(y: npt.NDArray[Any], pred: npt.NDArray[Any]) -> list[dict[str, Any]]:
    """Error of every (window, rotor) by true severity bin."""
    yt, pt = y.reshape(-1), pred.reshape(-1)
    rows = []
    for a, b in zip(SEVERITY_EDGES[:-1], SEVERITY_EDGES[1:], strict=True):
        m = (yt >= a) & (yt < b)
        if not m.any():
            continue
        e = 100.0 * np.abs(pt[m] - yt[m])
        rows.append({"bin": f"{100 * a:g}-{100 * b:g} %", "n": int(m.sum()),
                     "mae_pt": round(float(e.mean()), 3),
                     "acc_1pt": round(float(100 * np.mean(e <= 1.0)), 2)})  # fmt: skip
    return rows


def fmt_value(v: Any, sep: str = ", ") -> str:
    """A metric as report.md and the protocol tables print it (lists joined by ``sep``)."""
    if v is None:
        return "n/a"
    if isinstance(v, list):
        return sep.join(fmt_value(x, sep) for x in v)
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def report_md(
    name: str, m: dict[str, Any], extra: dict[str, Any], base: dict[str, Any] | None
) -> str:
    lines = [
        f"# Evaluation of `{name}`",
        "",
        f"Data `{extra['data']}`; {m['n_flights']} flights, {m['n_windows']} steady windows; "
        f"split `{m['split']}`"
        + ("" if extra["held_out"] else " (alert figures not held out)")
        + ".",
        f"Estimates averaged over {extra['smooth_s']:g} s (0: each window alone). "
        f"Calibration: {extra['calibration'] or 'none'}"
        + (
            f"; damage-response correction, slope {extra['response_slope']:+.2f}"
            if extra.get("response_slope")
            else ""
        )
        + (
            f" (**fitted on scored airframes {', '.join(extra['response_fit_overlap'])}**)"
            if extra.get("response_fit_overlap")
            else ""
        )
        + ".",
        *baseline_md(extra.get("in_flight_baseline")),
        "",
        "| metric | model | ridge baseline |",
        "|---|---|---|",
    ]
    for key in ("per_rotor_acc_1pt", "all_rotors_acc_1pt", "per_rotor_mae_pt", "isolation_acc"):
        lines.append(f"| {key} | {fmt_value(m[key])} | {fmt_value(base[key]) if base else 'n/a'} |")
    d = m["detection_delay_s"]
    lines += [
        f"| healthy_false_alarm_per_hour | {fmt_value(m['healthy_false_alarm_per_hour'])} | |",
        f"| detection_delay_s median / p90 | {fmt_value(d['median'])} / {fmt_value(d['p90'])} | |",
        f"| interval_coverage_90 | {fmt_value(m['interval_coverage_90'])} | |",
        "",
        f"Healthy flights: {extra['healthy_flights']} ({extra['healthy_hours']:.3f} h), "
        f"{extra['false_alarms']} alert(s); flights alerting: {extra['healthy_flights_alerting'] or 'none'}.",
        f"Detections: {extra['detections']}; missed: {extra['missed'] or 'none'}; "
        f"alerts naming another rotor: {extra['wrong_rotor_alerts'] or 'none'}; "
        f"alerts before onset: {extra['pre_onset_alerts'] or 'none'}.",
        f"Interval coverage on damaged rotors only: {fmt_value(extra['coverage_faulty_rotors'])}.",
        *bootstrap_md(extra.get("flight_bootstrap")),
        *confound_md(extra.get("cg_confound")),
        "",
        "## Error by severity",
        "",
        "| true severity | n | MAE (pt) | within 1 pt (%) |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r['bin']} | {r['n']} | {r['mae_pt']} | {r['acc_1pt']} |" for r in extra["by_severity"]
    ]
    lines += ["", "Plots: `damage_error.png`, `confusion.png`, `pred_vs_true.png`, "
              "`error_by_severity.png`, `detection_delay.png`.", ""]  # fmt: skip
    return "\n".join(lines)


def baseline_md(b: dict[str, Any] | None) -> list[str]:
    if not b:
        return []
    when = b["learnt_after_first_window_s"] or {}
    return [
        f"In-flight baseline ({b['steady_states']} steady states while every rotor reads below "
        f"{100 * b['max_severity']:g} % against a calibration, "
        f"{100 * b.get('unreferenced_max_severity', b['max_severity']):g} % without; after it, model "
        f"{'`' + b['after_model'] + '`' if b.get('after_model') else 'the same'}; the ridge "
        "baseline calibrated alike): learnt on "
        f"{b['flights_learnt']} flights (median {fmt_value(when.get('median'))} s, at most "
        f"{fmt_value(when.get('max'))} s after the first window); abandoned on "
        f"{len(b['abandoned'])}, too few steady states on {len(b['too_few_steady_states'])}."
    ]


def confound_md(c: dict[str, Any] | None) -> list[str]:
    if not c:
        return []
    return ["", f"Flight-variation confound (an oracle, `details.json` `cg_confound`): all rotors "
            f"{fmt_value(c['all_rotors_acc_1pt'])} %; with each faulty-rotor group's error fitted "
            f"as linear in the flight's CG shift removed {fmt_value(c['all_rotors_acc_1pt_cg_removed'])} % "
            f"({fmt_value(c['all_rotors_acc_1pt_cg_removed_shuffled'])} % with the flights' CG shifts "
            f"shuffled: chance), in all its drawn variation {fmt_value(c['all_rotors_acc_1pt_variation_removed'])} % "
            f"({fmt_value(c['all_rotors_acc_1pt_variation_removed_shuffled'])} % shuffled), only its mean "
            f"error {fmt_value(c['all_rotors_acc_1pt_bias_removed'])} %."]  # fmt: skip


def bootstrap_md(b: dict[str, Any] | None) -> list[str]:
    if not b:
        return []
    per = ", ".join(f"{lo:.2f}-{hi:.2f}" for lo, hi in b["per_rotor_acc_1pt"])
    lo, hi = b["all_rotors_acc_1pt"]
    iso = b["isolation_acc"]
    return [
        f"Flight bootstrap ({b['resamples']} draws of the {b['flights']} flights, "
        f"{100 * b['level']:g} % intervals): per-rotor {per}; all rotors {lo:.2f}-{hi:.2f}"
        + ("" if iso is None else f"; isolation {iso[0]:.2f}-{iso[1]:.2f}")
        + "."
    ]


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True, help="models/NAME.onnx")
    parser.add_argument("--data", required=True, help="folder of NAME.bin + NAME.json")
    parser.add_argument("--out", required=True, help="report folder")
    parser.add_argument(
        "--calibration", default=None, help="airframe.yaml, or a folder of <airframe id>.yaml"
    )
    parser.add_argument(
        "--baseline", default=None,
        help="ridge baseline JSON (RUN/baseline.json; with the in-flight baseline, the run of the "
        "model for after it, applied to the windows it judges)",
    )  # fmt: skip
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument(
        "--in-flight-baseline", choices=("auto", "on", "off"), default="auto",
        help="each flight's own baseline learnt in the air (monitor.model.baseline), as the daemon: "
        "auto (its default: for a motor-output model), on (every model), off",
    )  # fmt: skip
    parser.add_argument(
        "--in-flight-model", default="auto",
        help="the model for after the in-flight baseline is learnt: auto (the one beside "
        "--model, as the daemon picks it), none, or a file",
    )  # fmt: skip
    parser.add_argument(
        "--no-response-correction", action="store_true",
        help="calibrate the baseline only, not the damage response (response_slope 0)",
    )  # fmt: skip
    parser.add_argument(
        "--smooth-s", type=float, default=None,
        help="average of the estimates the daemon publishes (default: the daemon's, "
        f"{DecisionConfig().smooth_s:g} s; 0: each window alone)",
    )  # fmt: skip
    args = parser.parse_args(list(argv))
    decision = DecisionConfig() if args.smooth_s is None else DecisionConfig(smooth_s=args.smooth_s)
    m = evaluate(args.model, args.data, args.out, args.calibration, args.baseline,
                 decision=decision, threads=args.threads, plots=not args.no_plots,
                 response=not args.no_response_correction,
                 in_flight_baseline=BaselineConfig(enabled=args.in_flight_baseline == "on",
                                                   motor_outputs=args.in_flight_baseline != "off"),
                 in_flight_model=None if args.in_flight_model == "none" else args.in_flight_model)  # fmt: skip
    print(json.dumps({k: m[k] for k in METRIC_KEYS if k != "isolation_confusion"}))
    return 0
