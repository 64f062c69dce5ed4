"""``fdi-train evaluate --model models/NAME.onnx --data DIR --out REPORT [--calibration FILE|DIR]
[--baseline RUN/baseline.json]``: honest scores of an exported model, through ``monitor.model.infer``.

Which flights: when ``DIR`` is the model's own training data (same manifest hash), or holds some
of the model's test flights by name, only those test flights (``training.split``); otherwise every
flight in ``DIR``. No flight the model was trained or validated on is ever scored as held out: the
model's metadata records them (``train_flights``, ``val_flights``: names and the SHA-256 of their
logs), and evaluate refuses a set holding one, by name or by hash, and says which
(``training.heldout``). With the paper's random split, accuracy is scored on the random test
windows (``split: random``) and the alert figures on every flight (not held out: said in the
report).

Each flight is windowed at stride 1 (the daemon evaluates every state) through the monitor's batch
path, its estimates averaged over the daemon's ``decision.smooth_s`` (``smooth_series``, the
daemon's own filter; ``--smooth-s 0`` scores each window alone), and scored: steady windows for
accuracy and isolation (``training.scores``), transition windows by detection delay, and the
daemon's own alert rule (``monitor.decision.run_alert_rule``) on the whole series for false alarms
(healthy flights) and detection (mid-flight onsets of severity >= 0.05: delays of the detected,
``missed_faults`` of ``n_faults``). The ridge baseline's estimates are averaged alike, and an
all-zero predictor is scored on the same windows (``zero_floor``). With the random split the
windows are no sequence: scored one by one.

A window out of the model's noise domain (a card with ``rotor_noise``, ``monitor.model.noise``,
``--noise-margin``, the daemon's 2 by default) is a state the daemon says UNKNOWN for: it is left
out of every figure, the alert rule sees an unjudged state there, and the healthy hours count the
judged states only; ``details.json`` says how many (``noise_domain``). ``--noise-margin 0``
judges every window. A flight out of the domain for good is judged from the window that shows it
by the model for noisy vehicles (``--noisy-models``: auto, the project's ``models/realistic`` as
the daemon's ``model.noisy_models_dir``; none; or a folder), with its own alert levels from that
window on (``decision_switches``), as the daemon hands the flight over.

Writes ``metrics.json`` (exactly ``METRIC_KEYS``), ``baseline_metrics.json`` (the ridge baseline,
when given), ``details.json``, ``report.md`` and PNG plots.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.decision import DecisionConfig, run_alert_rule, smooth_series
from monitor.errors import ConfigError, FdiError, ModelError
from monitor.model.baseline import ABANDONED, BaselineConfig, InFlightBaseline, flight_published
from monitor.model.calibrate import Calibration
from monitor.model.infer import Model, ShippedModels, find_model, noisy_models_folder
from monitor.model.noise import NoiseGate, domain_windows
from monitor.model.several import gate_series, reads_flight_baseline
from monitor.pipeline.frames import frame_by_name
from monitor.pipeline.plausibility import PlausibilityConfig
from monitor.report.onray import Outcome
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
from training.evalreport import report_md
from training.fleet import iter_log_windows
from training.heldout import describe, refuse_seen, seen_by
from training.scores import (
    ISOLATION_MIN,
    Scores,
    accuracy_metrics,
    by_severity,
    cg_confound,
    coverage,
    flight_bootstrap,
    flight_variation,
    misses_by_flight,
    zero_floor,
)
from training.splits import make_split

log = logging.getLogger(__name__)

METRIC_KEYS = (
    "n_flights",
    "n_windows",
    "split",
    "per_rotor_acc_1pt",
    "all_rotors_acc_1pt",
    "per_rotor_mae_pt",
    "isolation_acc",
    "isolation_confusion",
    "healthy_false_alarm_per_hour",
    "healthy_flight_hours",
    "detection_delay_s",
    "n_faults",
    "missed_faults",
    "interval_coverage_90",
    "zero_floor",
)


@dataclass
class Alerts:
    """The daemon's alert rule over the scored flights."""

    false_alarms: int = 0
    healthy_s: float = 0.0
    healthy_flights_alerting: list[str] = field(default_factory=list)
    missed: list[str] = field(default_factory=list)
    wrong_rotor: list[str] = field(default_factory=list)
    pre_onset: list[str] = field(default_factory=list)
    # faults present from take-off (no onset to time a delay from): named at all, or not
    takeoff_named: list[str] = field(default_factory=list)
    takeoff_missed: list[str] = field(default_factory=list)
    # every fault scored for detection (mid-flight onsets of severity >= ``ISOLATION_MIN``):
    # (severity, delay in s, or None where missed)
    scored: list[tuple[float, float | None]] = field(default_factory=list)

    @property
    def delays(self) -> list[float]:
        """The delays of the detected faults."""
        return [d for _, d in self.scored if d is not None]

    @property
    def n_faults(self) -> int:
        """Faults scored for detection."""
        return len(self.scored)


@dataclass
class InFlightTally:
    """Where each flight's in-flight baseline was learnt (seconds after its first window), or
    abandoned, or not learnt for want of steady states."""

    ready: list[float] = field(default_factory=list)
    abandoned: list[str] = field(default_factory=list)
    none: list[str] = field(default_factory=list)


@dataclass
class Judge:
    """How every flight is judged: the daemon's models, rule, smoothing and baselines."""

    model: Model
    after: Model | None
    after_path: str | None
    ridge: Ridge | None
    cals: dict[str, Calibration] | Calibration | None
    decision: DecisionConfig
    cfg: Any  # the pipeline's (stride 1)
    ifb: BaselineConfig | None
    several: Model | None = None  # the model for several damaged rotors beside it
    noise: NoiseGate | None = None  # the model card's noise domain (monitor.model.noise)
    noise_s: float = PlausibilityConfig().noise_s
    # how a flight out of that domain for good is judged (the models for noisy vehicles)
    noisy: Judge | None = None


@dataclass
class Selection:
    """The flights to score, the split kind, whether they are held out and how that is known."""

    flights: list[FlightLabel]
    kind: str
    held_out: bool
    proof: dict[str, Any]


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


def select_flights(model: Model, data_dir: Path, labels: list[FlightLabel]) -> Selection:
    """The flights to score, none of them one the model was trained or validated on.

    The model's own data (its manifest hash), or a copy of it (a folder that holds some of its
    test flights by name: regenerated, merged anew, with other flights added): every flight but
    those it trained or validated on, which are left out and named in a warning; a model that
    records no training flights, only its test flights. Any other folder is unseen data: every
    flight, and a folder that holds a flight the model trained or validated on (by name or by
    log hash) is refused (``FdiError`` naming them). The paper's random split on its own data:
    its windows, not held out."""
    meta = model.meta
    split = dict(dict(meta.training).get("split") or {})
    kind = str(split.get("kind", "flight"))
    test = set(split.get("test_flights") or [])
    same = bool(meta.data_manifest_hash) and meta.data_manifest_hash == manifest_hash(data_dir)
    if same and kind == "random":
        return Selection(labels, "random", False, {"check": "none (random windows)"})
    # (a random split's "test flights" are every flight with a test window: no held-out flight)
    known = [lab for lab in labels if lab.name in test] if kind != "random" else []
    if same and not known:
        raise FdiError(f"{data_dir} is the model's training data but none of its test flights")
    if not meta.train_flights:
        log.warning(
            "%s records no training flights: held out only by its test flights' names",
            meta.name,
        )
        proof = {"check": "test-flight names only (no training flights recorded)"}
        return Selection(known or labels, "flight", True, proof)
    if not known:
        refuse_seen(labels, meta.train_flights, meta.val_flights, meta.name)
        return Selection(labels, "flight", True, held_out_proof(meta, labels, {}))
    seen = seen_by(labels, meta.train_flights, meta.val_flights)
    if seen and not same:
        log.warning(
            "%s holds %d of the model's %d test flights and %d flights it trained or validated "
            "on, left out: %s",
            data_dir,
            len(known),
            len(test),
            len(seen),
            describe(seen),
        )
    flights = [lab for lab in labels if lab.name not in seen]
    return Selection(flights, "flight", True, held_out_proof(meta, flights, seen))


def held_out_proof(meta: Any, flights: list[FlightLabel], seen: dict[str, str]) -> dict[str, Any]:
    """How the scored flights are known to be held out (the report's held-out proof)."""
    by_hash = sum(1 for why in seen.values() if "the log of" in why)
    hashed = all(meta.train_flights.values()) and all(meta.val_flights.values())
    return {
        "check": "names and log SHA-256" if hashed else "names only, no log hashes recorded",
        "train_flights": len(meta.train_flights),
        "val_flights": len(meta.val_flights),
        "scored_flights": len(flights),
        "left_out": len(seen),
        "left_out_by_hash": by_hash,
    }


def load_model(path: str | Path, threads: int, response: bool) -> Model:
    """The model to judge with, refused when it judges only after the in-flight baseline."""
    model = Model.load(path, threads=threads)
    if not response:  # the calibrated figures without the damage-response correction
        model.meta = replace(model.meta, response_slope=0.0)
    if model.meta.after_in_flight_baseline:
        raise ModelError(
            f"{path} judges windows calibrated by the in-flight baseline only: give it as "
            "--in-flight-model beside the model it follows, with --in-flight-baseline"
        )
    return model


def model_beside_path(
    model_path: str | Path, model: Model, given: str | Path | None, role: str
) -> str | None:
    """The model of ``role`` beside ``model`` ("after": for after the in-flight baseline,
    "several": for several damaged rotors): ``auto`` as the daemon picks it (the one beside
    ``model_path`` that fits), ``None``, or the file given."""
    if given != "auto":
        return None if given is None else str(given)
    picker = ShippedModels("", str(Path(model_path).parent))
    pick = picker.in_flight if role == "after" else picker.several
    try:
        found = pick(frame_by_name(model.meta.frame), model.meta.rotor_channel)  # type: ignore[arg-type]
    except FdiError:  # a frame the monitor does not serve: check_compatible says so
        found = None
    return str(found.path) if found is not None else None


def make_judge(
    model_path: str | Path,
    model: Model,
    sel: Selection,
    calibration: str | None,
    baseline: str | Path | None,
    decision: DecisionConfig,
    threads: int,
    in_flight_baseline: BaselineConfig | None,
    in_flight_model: str | Path | None,
    several_model: str | Path | None = None,
    noise_margin: float | None = None,
    noisy_models: str | Path | None = None,
) -> Judge:
    """The daemon's way of judging ``model``'s flights. ``in_flight_model`` and
    ``several_model``: "auto" (the one beside ``model_path`` that fits, as the daemon picks the
    shipped ones), ``None`` (none) or a file. ``noise_margin``: the daemon's
    ``plausibility.noise_margin`` (None: its default; 0: no noise domain). ``noisy_models``:
    the daemon's ``model.noisy_models_dir`` ("auto": the project's ``models/realistic``, None:
    none, or a folder), whose model for the frame and rotor channel judges a flight out of the
    noise domain for good, from the window that shows it, as the daemon hands it over."""
    meta = model.meta
    after_path = model_beside_path(model_path, model, in_flight_model, "after")
    after = Model.load(after_path, threads=threads) if after_path else None
    if after is not None and not after.meta.after_in_flight_baseline:
        raise ModelError(f"{after_path} was not trained for after the in-flight baseline")
    # as the daemon: by default a motor-output model's flights learn one (monitor.model.baseline)
    ifb_cfg = in_flight_baseline if in_flight_baseline is not None else BaselineConfig()
    # the paper's random split scores windows one by one: no flight to learn a baseline in
    ifb = ifb_cfg if ifb_cfg.active(meta.rotor_channel) and sel.kind != "random" else None
    ifb = ifb.for_after_model(after) if ifb is not None else None
    if after is not None and ifb is None:
        if in_flight_model not in (None, "auto"):
            raise ConfigError(
                "an in-flight model needs the in-flight baseline (--in-flight-baseline on)"
            )
        after, after_path = None, None
    # As the daemon: ESC RPM where the log has it (an RPM model refuses a log without); a motor
    # output model reads motor outputs even where RPM exists.
    channel = "pwm" if meta.rotor_channel == "pwm" else "auto"
    several = _several_model(model_path, model, several_model, threads)
    noise = NoiseGate.for_model(
        meta, PlausibilityConfig().noise_margin if noise_margin is None else noise_margin
    )
    noisy = None
    if noise is not None and noisy_models is not None:
        noisy = _noisy_judge(model, noisy_models, sel, calibration, decision, threads, ifb_cfg)
    return Judge(
        model,
        after,
        after_path,
        Ridge.load(baseline) if baseline else None,
        load_calibrations(calibration),
        decision.for_model(meta.alert_levels),
        pipeline_cfg(meta.rate_hz, meta.window, 1, channel),
        ifb,
        several,
        noise,
        noisy=noisy,
    )


def _shown(path: Path) -> str:
    """A model's path as a report shows it: from the working folder where it lies under it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _noisy_judge(
    model: Model,
    noisy_models: str | Path,
    sel: Selection,
    calibration: str | None,
    decision: DecisionConfig,
    threads: int,
    ifb: BaselineConfig,
) -> Judge | None:
    """The judge of the model for noisy vehicles that serves ``model``'s frame and rotor channel
    (its own alert levels, in-flight baseline and model for after it, as the daemon's noisy set
    has them; no several-rotor model, no noise domain of its own); None where none serves."""
    folder = noisy_models_folder("" if noisy_models == "auto" else str(noisy_models))
    if folder is None:
        return None
    try:
        path = find_model(folder, model.meta.frame, model.meta.rotor_channel)  # type: ignore[arg-type]
    except FdiError:
        return None
    noisy = Model.load(path, threads=threads)
    return make_judge(path, noisy, sel, calibration, None, decision, threads, ifb, "auto", None, 0)


def _several_model(
    model_path: str | Path, model: Model, several_model: str | Path | None, threads: int
) -> Model | None:
    path = model_beside_path(model_path, model, several_model, "several")
    if path is None:
        return None
    several = Model.load(path, threads=threads)
    if several.meta.several_level is None:
        raise ModelError(f"{path} is not a model for several damaged rotors")
    return several


def check_after_model(j: Judge, sel: Selection) -> None:
    """The model for after the in-flight baseline, the model for several damaged rotors and the
    models for noisy vehicles judge the same flights: none of them may be one they trained or
    validated on either (``FdiError``); the proof says so."""
    if j.noisy is not None and sel.kind != "random":
        nm = j.noisy.model.meta
        refuse_seen(sel.flights, nm.train_flights, nm.val_flights, nm.name)
        sel.proof["noisy_model"] = {
            "name": nm.name,
            "file": _shown(j.noisy.model.path),
            "train_flights": len(nm.train_flights),
            "val_flights": len(nm.val_flights),
        }
        if j.noisy.after is not None:
            am = j.noisy.after.meta
            refuse_seen(sel.flights, am.train_flights, am.val_flights, am.name)
    if j.several is not None and sel.kind != "random":
        sm = j.several.meta
        refuse_seen(sel.flights, sm.train_flights, sm.val_flights, sm.name)
        sel.proof["several_model"] = {
            "name": sm.name,
            "train_flights": len(sm.train_flights),
            "val_flights": len(sm.val_flights),
        }
    if j.after is None or sel.kind == "random":
        return
    am = j.after.meta
    if not am.train_flights:
        sel.proof["after_model"] = "records no training flights"
        return
    refuse_seen(sel.flights, am.train_flights, am.val_flights, am.name)
    sel.proof["after_model"] = {
        "train_flights": len(am.train_flights),
        "val_flights": len(am.val_flights),
    }


def published_series(
    j: Judge,
    name: str,
    tl: Any,
    x: npt.NDArray[np.float32],
    t_end: npt.NDArray[np.float64],
    cal: Calibration | None,
    tally: InFlightTally,
    segment: npt.ArrayLike | None = None,
    domain: tuple[npt.NDArray[np.bool_], list[tuple[int, int]]] | None = None,
) -> tuple[tuple[npt.NDArray[np.float32], ...], InFlightBaseline | None]:
    """What the daemon publishes for one flight's windows (severity, lo, hi), and its in-flight
    baseline when one is learnt. A window out of the model's noise domain (``j.noise``, the
    windows' ``segment`` as the daemon's flights) is a state the daemon does not judge: NaN,
    the average reset after it, the baseline not fed it; the rest of a flight out of it for good
    is the model for noisy vehicles'. ``domain``: ``noise_domain`` of these windows, where the
    caller has it."""
    refused, spans = domain if domain is not None else noise_domain(j, x, segment)
    if not refused.any():
        return _published(j, name, tl, x, t_end, cal, tally, None)
    idx = np.flatnonzero(~refused)
    shape = (len(t_end), j.model.meta.rotor_count)
    out = tuple(np.full(shape, np.nan, np.float32) for _ in range(3))
    bl = None
    if idx.size:
        breaks = np.r_[False, np.diff(idx) > 1]
        judged, bl = _published(j, name, tl, x[idx], t_end[idx], cal, tally, breaks)
        for o, part in zip(out, judged, strict=True):
            o[idx] = part
    elif j.ifb is not None:
        tally.none.append(name)
    if j.noisy is not None:  # the rest of each flight out of the domain: the noisy set's
        for a, b in spans:
            part, _ = _published(j.noisy, name, tl, x[a:b], t_end[a:b], cal, tally, None)
            for o, p in zip(out, part, strict=True):
                o[a:b] = p
    return out, bl


def noise_domain(
    j: Judge, x: npt.NDArray[np.float32], segment: npt.ArrayLike | None
) -> tuple[npt.NDArray[np.bool_], list[tuple[int, int]]]:
    """The windows the vehicle's model does not judge, and the spans out of its domain for good
    (``monitor.model.noise.domain_windows``; none without a noise domain)."""
    if j.noise is None:
        return np.zeros(len(x), bool), []
    return domain_windows(j.noise, j.noise_s, 1.0 / j.model.meta.rate_hz, x, segment)


def decision_switches(
    j: Judge, spans: Sequence[tuple[int, int]], n: int
) -> list[tuple[int, DecisionConfig]]:
    """Where the alert rule takes the levels of the model for noisy vehicles (each span out of
    the domain for good, ``noise_domain``, of a flight's ``n`` windows) and back at the end of
    that flight, as the daemon's rule does."""
    if j.noisy is None:
        return []
    out: list[tuple[int, DecisionConfig]] = []
    for a, b in spans:
        out.append((a, j.noisy.decision))
        if b < n:
            out.append((b, j.decision))
    return out


def _runs(breaks: npt.NDArray[np.bool_] | None, n: int) -> list[slice]:
    """The runs of consecutive judged windows: one, or one more after every break."""
    cuts = [] if breaks is None else np.flatnonzero(breaks).tolist()
    edges = [0, *cuts, n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _published(
    j: Judge,
    name: str,
    tl: Any,
    x: npt.NDArray[np.float32],
    t_end: npt.NDArray[np.float64],
    cal: Calibration | None,
    tally: InFlightTally,
    breaks: npt.NDArray[np.bool_] | None,
) -> tuple[tuple[npt.NDArray[np.float32], ...], InFlightBaseline | None]:
    """``published_series`` of the judged windows, ``breaks`` where the daemon reset the
    average (the states between were not judged)."""
    meta = j.model.meta
    runs = _runs(breaks, len(t_end))
    if j.ifb is None:
        pr = j.model.predict(x, calibration=cal)
        own = _by_run(
            runs,
            lambda r: smooth_series(
                j.decision.smooth_s, t_end[r], pr.severity[r], pr.lo[r], pr.hi[r]
            ),
        )
        return _gated(j, x, t_end, cal, own, runs), None
    bl = InFlightBaseline(
        j.ifb,
        meta.frame,
        meta.rotor_channel,
        list(tl.feature_names),
        list(meta.rotor_index),
        meta.rate_hz,
        cal.pwm_min_us if cal is not None else tl.pwm_min_us,
    )
    published = flight_published(j.model, x, t_end, j.decision.smooth_s, cal, bl, j.after, breaks)
    learnt = None
    if bl.ready_t_s is not None and bl.calibration is not None and reads_flight_baseline(j.after):
        learnt = (int(np.searchsorted(t_end, bl.ready_t_s, side="right")), bl.calibration)
    published = _gated(j, x, t_end, cal, published, runs, learnt)
    if bl.ready_t_s is not None:
        tally.ready.append(bl.ready_t_s - float(t_end[0]))
    elif bl.state == ABANDONED:
        tally.abandoned.append(name)
    else:
        tally.none.append(name)
    return published, bl


def _gated(
    j: Judge,
    x: npt.NDArray[np.float32],
    t_end: npt.NDArray[np.float64],
    cal: Calibration | None,
    own: tuple[npt.NDArray[np.float32], ...],
    runs: Sequence[slice],
    learnt: tuple[int, Calibration] | None = None,
) -> tuple[npt.NDArray[np.float32], ...]:
    """With a model for several damaged rotors, what the daemon publishes state by state
    (``monitor.model.several.gate_series``, afresh in each run of judged windows); else
    ``own``. ``learnt``: the first window after the flight's in-flight baseline was learnt and
    its calibration, which the several-rotor model reads from there on, as the daemon's does
    (``monitor.model.several.reads_flight_baseline``)."""
    if j.several is None or j.several.meta.several_level is None:
        return own
    level = j.several.meta.several_level
    i0, flight_cal = learnt if learnt is not None else (len(t_end), None)
    parts = [(slice(0, i0), cal), (slice(i0, len(t_end)), flight_cal)]
    preds = [j.several.predict(x[r], calibration=c) for r, c in parts if r.stop > r.start]
    series = tuple(np.concatenate([getattr(p, k) for p in preds]) for k in ("severity", "lo", "hi"))
    return _by_run(
        runs,
        lambda r: gate_series(
            level,
            j.decision.smooth_s,
            t_end[r],
            tuple(a[r] for a in own),
            tuple(a[r] for a in series),
        ),
    )


def _by_run(
    runs: Sequence[slice], series: Callable[[slice], tuple[npt.NDArray[np.float32], ...]]
) -> tuple[npt.NDArray[np.float32], ...]:
    """``series`` (severity, lo, hi) of each run of judged windows, afresh in each, joined."""
    parts = [series(r) for r in runs]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3))


def ridge_series(
    j: Judge,
    x: npt.NDArray[np.float32],
    t_end: npt.NDArray[np.float64],
    cal: Calibration | None,
    bl: InFlightBaseline | None,
) -> npt.NDArray[np.float32]:
    """The ridge baseline's estimates, calibrated and averaged as the model's."""
    assert j.ridge is not None
    meta = j.model.meta
    xb = x if cal is None else cal.apply(x, meta.rotor_index, meta.baseline_share or None)
    if bl is not None and bl.calibration is not None:  # as the model: calibrated after it
        later = t_end > float(bl.ready_t_s or 0.0)
        xb[later] = bl.calibration.apply(x[later], meta.rotor_index)
    return smooth_series(j.decision.smooth_s, t_end, j.ridge.predict(xb))[0]


def tally_alerts(
    decision: DecisionConfig,
    lab: FlightLabel,
    t_end: npt.NDArray[np.float64],
    severity: npt.NDArray[np.float32],
    rate_hz: float,
    a: Alerts,
    valid: npt.NDArray[np.bool_] | None = None,
    switches: Sequence[tuple[int, DecisionConfig]] = (),
) -> None:
    """The daemon's alert rule on one flight's published series: false alarms on a healthy
    flight; per fault scored for detection, its delay or its miss. ``valid`` (N,): the states
    judged (the others UNKNOWN: no alert, and not counted in the healthy hours); ``switches``:
    where another model's levels take over (``decision_switches``)."""
    series = run_alert_rule(decision, t_end, severity, valid, switches)
    alerts = [al for al in series.alerts if al.old.value == 0]
    if lab.healthy:
        a.false_alarms += len(alerts)
        share = 1.0 if valid is None else float(np.mean(valid))
        a.healthy_s += (float(t_end[-1] - t_end[0]) + 1.0 / rate_hz) * share
        if alerts:
            a.healthy_flights_alerting.append(lab.name)
        return
    for f in lab.faults:
        onset, sev, rotor = float(f.get("onset_s") or 0.0), float(f["severity"]), int(f["rotor"])
        if any(al.t_s < onset for al in alerts):
            a.pre_onset.append(lab.name)
        if sev < ISOLATION_MIN:
            continue
        what = f"{lab.name} (rotor {rotor}, {100 * sev:.1f} %)"
        if onset <= 0.0 or onset < t_end[0]:  # there before the first window: no delay to time
            named = any(al.rotor == rotor for al in alerts)
            (a.takeoff_named if named else a.takeoff_missed).append(what)
            continue
        hit = [al.t_s for al in alerts if al.rotor == rotor and al.t_s >= onset]
        if any(al.rotor != rotor and al.t_s >= onset for al in alerts):
            a.wrong_rotor.append(lab.name)
        if not hit:
            a.missed.append(what)
        a.scored.append((sev, hit[0] - onset if hit else None))


DETECTION_BINS = (0.05, 0.075, 0.10, 0.125, 0.15, 0.175, 0.20)


def detection_by_severity(scored: Sequence[tuple[float, float | None]]) -> dict[str, Any]:
    """Which damage the alert rule names: per severity bin of the scored faults, how many and
    how many named (with their median delay); the smallest severity named, and the severity
    from which every fault is named (None where the largest one is missed)."""
    sev = np.array([s for s, _ in scored], float)
    delay = np.array([np.nan if d is None else d for _, d in scored], float)
    named = ~np.isnan(delay)
    bins = []
    edges = (*DETECTION_BINS, np.inf)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (sev >= lo) & (sev < hi)
        hits = delay[inside & named]
        bins.append(
            {
                "bin": f"{100 * lo:g}-{100 * hi:g} %" if np.isfinite(hi) else f">= {100 * lo:g} %",
                "n": int(inside.sum()),
                "named": int(hits.size),
                "median_delay_s": round(float(np.median(hits)), 2) if hits.size else None,
            }
        )
    above = sev[sev > sev[~named].max()] if not named.all() else sev
    return {
        "bins": bins,
        "smallest_named_pct": round(100 * float(sev[named].min()), 1) if named.any() else None,
        "all_named_from_pct": round(100 * float(above.min()), 1) if above.size else None,
    }


def score_flight(
    j: Judge,
    k: int,
    lab: FlightLabel,
    windows: Outcome[Any],
    s: Scores,
    a: Alerts,
    tally: InFlightTally,
) -> bool:
    """Judge and score flight ``k`` from its windows (``log_windows``, read here or on Ray);
    False when it is skipped (logged)."""
    try:
        tl, w = windows.get()
    except FdiError as exc:
        log.warning("%s skipped: %s", lab.name, exc)
        return False
    for m in (j.model, j.after) if j.after is not None else (j.model,):
        m.check_compatible(
            frame_name(tl.frame), str(tl.rotor_channel), tl.rate_hz, tl.feature_names
        )
    if len(w) == 0:
        log.warning("%s: no window", lab.name)
        return False
    cal = calibration_for(j.cals, lab)
    t_end = np.asarray(w.t_end_s, np.float64)
    y, _, transition = window_labels(lab, t_end, j.cfg)
    domain = noise_domain(j, w.x, w.segment)
    published, bl = published_series(j, lab.name, tl, w.x, t_end, cal, tally, w.segment, domain)
    judged = np.isfinite(published[0]).all(axis=1)  # the others out of the noise domain
    s.y.append(y)
    s.pred.append(published[0])
    s.lo.append(published[1])
    s.hi.append(published[2])
    s.steady.append(~transition & judged)
    s.refused.append(~judged)
    s.flight.append(np.full(len(y), k, np.int32))
    if j.ridge is not None:
        s.base.append(ridge_series(j, w.x, t_end, cal, bl))
    switches = decision_switches(j, domain[1], len(t_end))
    tally_alerts(j.decision, lab, t_end, published[0], j.model.meta.rate_hz, a, judged, switches)
    return True


@dataclass
class Scored:
    """The scored windows' arrays (steady windows marked) and their flights."""

    y: npt.NDArray[Any]
    pred: npt.NDArray[Any]
    lo: npt.NDArray[Any]
    hi: npt.NDArray[Any]
    steady: npt.NDArray[np.bool_]
    base: npt.NDArray[Any] | None
    flight: npt.NDArray[Any]  # index into ``flights``
    flights: list[FlightLabel]
    refused: npt.NDArray[np.bool_] | None = None  # windows out of the noise domain

    @property
    def n_windows(self) -> int:
        return int(self.steady.sum())

    def steady_arrays(self) -> tuple[npt.NDArray[Any], ...]:
        m = self.steady
        return self.y[m], self.pred[m], self.lo[m], self.hi[m], self.flight[m]


def scored_flights(s: Scores, used: list[FlightLabel], has_ridge: bool) -> Scored:
    return Scored(
        s.cat("y"),
        s.cat("pred"),
        s.cat("lo"),
        s.cat("hi"),
        s.cat("steady").astype(bool),
        s.cat("base") if has_ridge else None,
        s.cat("flight"),
        list(used),
        s.cat("refused").astype(bool),
    )


def scored_random_windows(j: Judge, d: Path, labels: list[FlightLabel]) -> Scored:
    """The paper's random split: the split's own test windows (steady ones), one by one."""
    meta = j.model.meta
    stride = int(meta.training.get("stride", 10))
    ds = build_dataset(d, None, meta.rate_hz, meta.window, stride, rotor_channel=meta.rotor_channel)
    sp = dict(meta.training["split"])
    split = make_split(ds, "random", int(sp["seed"]), float(sp["val_frac"]), float(sp["test_frac"]))
    idx = split.test[~ds.transition[split.test]]
    xt = np.asarray(ds.x[idx], np.float32)
    prt = j.model.predict(xt)
    by_name = {lab.name: lab for lab in labels}
    return Scored(
        ds.y[idx],
        prt.severity,
        prt.lo,
        prt.hi,
        np.ones(len(idx), bool),
        j.ridge.predict(xt) if j.ridge is not None else None,
        ds.flight[idx],
        [by_name[f["name"]] for f in ds.flights],
    )


def headline_metrics(sc: Scored, a: Alerts, n_flights: int, split_kind: str) -> dict[str, Any]:
    """``metrics.json``: exactly ``METRIC_KEYS``."""
    y, pred, lo, hi, _ = sc.steady_arrays()
    hours = a.healthy_s / 3600.0
    metrics: dict[str, Any] = {
        "n_flights": n_flights,
        "n_windows": sc.n_windows,
        "split": split_kind,
        **accuracy_metrics(y, pred),
        "healthy_false_alarm_per_hour": round(a.false_alarms / hours, 3) if hours > 0 else None,
        "healthy_flight_hours": round(hours, 4),
        "detection_delay_s": {
            "median": round(float(np.median(a.delays)), 2) if a.delays else None,
            "p90": round(float(np.quantile(a.delays, 0.9)), 2) if a.delays else None,
        },
        "n_faults": a.n_faults,
        "missed_faults": len(a.missed),
        "interval_coverage_90": coverage(y, lo, hi),
        "zero_floor": zero_floor(y),
    }
    assert tuple(metrics) == METRIC_KEYS
    return metrics


def in_flight_details(j: Judge, tally: InFlightTally) -> dict[str, Any] | None:
    if j.ifb is None:
        return None
    r = tally.ready
    return {
        **asdict(j.ifb),
        "after_model": j.after_path,
        "flights_learnt": len(r),
        "learnt_after_first_window_s": {
            "median": round(float(np.median(r)), 2),
            "max": round(float(np.max(r)), 2),
        }
        if r
        else None,
        "abandoned": tally.abandoned,
        "too_few_steady_states": tally.none,
    }


def details(
    j: Judge,
    sel: Selection,
    sc: Scored,
    a: Alerts,
    tally: InFlightTally,
    used: list[FlightLabel],
    where: dict[str, Any],
) -> dict[str, Any]:
    """``details.json``: everything behind the headline figures."""
    y, pred, lo, hi, fl = sc.steady_arrays()
    faulty = y >= 0.005
    random = sel.kind == "random"
    return {
        **where,
        "held_out": sel.held_out,
        "held_out_proof": sel.proof,
        "healthy_flights": sum(lab.healthy for lab in used),
        "healthy_hours": round(a.healthy_s / 3600.0, 4),
        "false_alarms": a.false_alarms,
        "healthy_flights_alerting": a.healthy_flights_alerting,
        "detections": len(a.delays),
        "missed": a.missed,
        "wrong_rotor_alerts": a.wrong_rotor,
        "pre_onset_alerts": sorted(set(a.pre_onset)),
        "takeoff_faults_named": a.takeoff_named,
        "takeoff_faults_missed": a.takeoff_missed,
        "delays_s": [round(v, 2) for v in a.delays],
        "detection_by_severity": detection_by_severity(a.scored),
        "by_severity": by_severity(y, pred),
        "misses_by_flight": misses_by_flight(y, pred, fl, [lab.name for lab in sc.flights]),
        "cg_confound": cg_confound(y, pred, flight_variation(sc.flights)[fl], fl),
        "coverage_faulty_rotors": coverage(y[faulty], lo[faulty], hi[faulty]),
        "decision": asdict(j.decision),
        # the random split's windows are no sequence: scored one by one, not averaged
        "smooth_s": 0.0 if random else j.decision.smooth_s,
        "response_slope": j.model.meta.response_slope if j.cals is not None else 0.0,
        "in_flight_baseline": in_flight_details(j, tally),
        "response_fit_overlap": response_fit_overlap(j.model.meta, used)
        if j.cals is not None
        else [],
        # random split: windows of one flight on both sides, no flight to resample
        "flight_bootstrap": None if random else flight_bootstrap(y, pred, fl),
        "noise_domain": noise_details(j, sc),
    }


def noise_details(j: Judge, sc: Scored) -> dict[str, Any] | None:
    """The windows the daemon would not judge with this model for their noise (rotor channels,
    or the flight's body rates; left out of every figure); None where the card has no noise
    domain or the margin is 0."""
    if j.noise is None:
        return None
    refused = sc.refused if sc.refused is not None else np.zeros(0, bool)
    flights = {int(f) for f in sc.flight[refused]} if refused.size else set()
    rates = j.noise.rates
    return {
        "noisy_model": None if j.noisy is None else _shown(j.noisy.model.path),
        "limit": round(j.noise.limit, 3),
        "unit": j.noise.unit,
        "margin": j.noise.margin,
        "rate_limit_deg_s": None if rates is None else round(rates.limit, 3),
        "hold_s": j.noise_s,
        "windows": int(refused.size),
        "windows_refused": int(refused.sum()),
        "windows_refused_pct": round(100.0 * float(refused.mean()), 2) if refused.size else 0.0,
        "flights_with_a_refused_window": len(flights),
    }


def write_outputs(
    out: Path,
    name: str,
    metrics: dict[str, Any],
    extra: dict[str, Any],
    sc: Scored,
    a: Alerts,
    plots: bool,
) -> None:
    y, pred, _, _, _ = sc.steady_arrays()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    base_metrics = None
    if sc.base is not None:
        base_metrics = accuracy_metrics(y, sc.base[sc.steady])
        (out / "baseline_metrics.json").write_text(json.dumps(base_metrics, indent=1))
    (out / "details.json").write_text(json.dumps(extra, indent=1, default=str))
    if plots:
        from training.plots import write_plots

        conf = metrics["isolation_confusion"]
        write_plots(out, y, pred, conf, a.delays, extra["by_severity"])
    (out / "report.md").write_text(report_md(name, metrics, extra, base_metrics))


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
    ray: str | None = None,  # logs read on Ray: "" a local Ray, else the cluster's address
    several_model: str | Path | None = "auto",
    noise_margin: float | None = None,
    noisy_models: str | Path | None = "auto",
) -> dict[str, Any]:
    """Score ``model_path`` on the held-out flights of ``data_dir`` as the daemon would judge them
    (its smoothing, its alert rule, ``in_flight_baseline`` when enabled, its noise domain with
    ``noise_margin``: None the daemon's default, 0 none, and the models for noisy vehicles of
    ``noisy_models`` for a flight out of it); write the report."""
    d, out = Path(data_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = load_model(model_path, threads, response)
    labels = list_flights(d)
    sel = select_flights(model, d, labels)
    j = make_judge(
        model_path,
        model,
        sel,
        calibration,
        baseline,
        decision or DecisionConfig(),
        threads,
        in_flight_baseline,
        in_flight_model,
        several_model,
        noise_margin,
        noisy_models,
    )
    check_after_model(j, sel)
    s, a, tally = Scores(), Alerts(), InFlightTally()
    windows_of = iter_log_windows([lab.log_path for lab in sel.flights], j.cfg, ray)
    used = [
        lab
        for k, (lab, windows) in enumerate(zip(sel.flights, windows_of, strict=True))
        if score_flight(j, k, lab, windows, s, a, tally)
    ]
    if not used:
        raise FdiError(f"no flight of {d} could be scored")
    # the flights' indices in ``s.flight`` are those of sel.flights
    sc = scored_flights(s, sel.flights, j.ridge is not None)
    if sel.kind == "random":
        sc = scored_random_windows(j, d, labels)
    metrics = headline_metrics(sc, a, len(used), sel.kind)
    where = {
        "model": str(model_path),
        "data": str(d),
        "calibration": calibration,
        "several_model": None if j.several is None else _shown(j.several.path),
        "noisy_model": None if j.noisy is None else _shown(j.noisy.model.path),
    }
    extra = details(j, sel, sc, a, tally, used, where)
    write_outputs(out, model.meta.name, metrics, extra, sc, a, plots)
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


def decision_of_args(smooth_s: float | None, warning: float | None) -> DecisionConfig:
    """The daemon's rule (the model card's levels applied by ``make_judge``), or the levels given
    on the command line instead of the card's."""
    if smooth_s is None and warning is None:
        return DecisionConfig()
    return DecisionConfig(from_model=False).with_levels(warning_severity=warning, smooth_s=smooth_s)


MODEL_ARGS = ("in_flight_model", "several_model", "noisy_models")  # auto, none or a path


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fdi-train evaluate", description=__doc__.split("\n")[0])
    parser.add_argument("--model", required=True, help="models/NAME.onnx")
    parser.add_argument("--data", required=True, help="folder of NAME.bin + NAME.json")
    parser.add_argument("--out", required=True, help="report folder")
    parser.add_argument(
        "--calibration", default=None, help="airframe.yaml, or a folder of <airframe id>.yaml"
    )
    parser.add_argument(
        "--baseline",
        default=None,
        help="ridge baseline JSON (RUN/baseline.json; with the in-flight baseline, the run of the "
        "model for after it, applied to the windows it judges)",
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument(
        "--in-flight-baseline",
        choices=("auto", "on", "off"),
        default="auto",
        help="each flight's own baseline learnt in the air (monitor.model.baseline), as the daemon: "
        "auto (its default: for a motor-output model), on (every model), off",
    )
    for flag, what in (
        ("--in-flight-model", "the model for after the in-flight baseline is learnt"),
        ("--several-model", "the model for several damaged rotors beside it (model.several)"),
    ):
        parser.add_argument(
            flag,
            default="auto",
            help=f"{what}: auto (the one beside --model, as the daemon picks it), none, or a file",
        )
    parser.add_argument(
        "--noisy-models",
        default="auto",
        help="the models for a flight out of the noise domain (model.noisy_models_dir): auto "
        "(the project's models/realistic, as the daemon), none (such a flight is not judged), "
        "or a folder",
    )
    parser.add_argument(
        "--no-response-correction",
        action="store_true",
        help="calibrate the baseline only, not the damage response (response_slope 0)",
    )
    parser.add_argument(
        "--smooth-s",
        type=float,
        default=None,
        help="average of the estimates the daemon publishes (default: the daemon's, "
        f"{DecisionConfig().smooth_s:g} s, or the model card's alert_levels; 0: each window "
        "alone); with it, the card's levels are not used",
    )
    parser.add_argument(
        "--warning-severity",
        type=float,
        default=None,
        help="the alert rule's warning level (default: the daemon's, "
        f"{DecisionConfig().warning_severity:g}, or the model card's alert_levels); with it, "
        "the card's levels are not used",
    )
    parser.add_argument(
        "--noise-margin",
        type=float,
        default=None,
        help="the daemon's noise domain (plausibility.noise_margin, default "
        f"{PlausibilityConfig().noise_margin:g}): windows noisier than this many times the "
        "card's rotor_noise are not judged, as the daemon says UNKNOWN for them; 0: every window",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="read the logs on Ray: a local Ray of 2 workers, or ADDRESS",
    )
    return parser


def main(argv: Sequence[str]) -> int:
    args = _parser().parse_args(list(argv))
    m = evaluate(
        args.model,
        args.data,
        args.out,
        args.calibration,
        args.baseline,
        decision=decision_of_args(args.smooth_s, args.warning_severity),
        threads=args.threads,
        plots=not args.no_plots,
        response=not args.no_response_correction,
        in_flight_baseline=BaselineConfig(
            enabled=args.in_flight_baseline == "on", motor_outputs=args.in_flight_baseline != "off"
        ),
        **{k: None if getattr(args, k) == "none" else getattr(args, k) for k in MODEL_ARGS},
        ray=args.ray,
        noise_margin=args.noise_margin,
    )
    print(json.dumps({k: m[k] for k in METRIC_KEYS if k != "isolation_confusion"}))
    return 0
