"""``python -m training.alertlevels --model models/NAME.onnx --data DIR --out FILE [--apply]``:
the alert rule's levels for a model, chosen on its validation flights.

The daemon's default rule (``monitor.decision.DecisionConfig``: warning at 5 %, estimates averaged
over 1 s) suits a model whose healthy estimates stay well below 5 %. From the motor outputs of a
realistic vehicle they do not: the slow wander of the motor shares puts a healthy 10 s window
several points of severity off (docs/frames.md, "The noise floor of motor outputs"), and at 5 %
such a model raises tens of false alarms an hour. Its levels are therefore chosen for it, on the
flights that chose its epoch and its interval (the validation flights its card names), never on
its test flights:

1. every validation flight is judged as the daemon judges it (``training.evaluate``'s judge: its
   in-flight baseline and the model for after it, the same alert rule), its estimates averaged
   over each ``smooth_s`` of the grid;
2. for each ``smooth_s``, the *quiet level* is the smallest warning level of the grid from which
   no higher level raises an alert on a healthy rotor: none on a healthy flight, none before a
   fault's onset;
3. the warning level is the quiet level plus ``margin`` (the validation set holds well under an
   hour of healthy flight: the margin is what keeps a quiet level from being the set's own);
4. the ``smooth_s`` kept is the one whose level detects the most validation faults (severity 5 %
   and more, the alert on the damaged rotor after the onset), then the shortest median delay,
   then the shortest average.

Where the daemon's default rule is itself quiet on the validation flights, it is kept: the levels
are only ever raised above the default, never lowered below it.

A split's validation flights hold a few tenths of an hour of healthy flight: a level quiet there
is not quiet for an hour. ``--healthy DIR`` adds healthy flights to the sweep (steps 1 and 2),
generated for this choice with seeds of their own so that no test set holds them. Each is
checked against the card's training and validation flights, by name and by its log's hash; a
flight the model has seen, or a damaged one, is an error.

The critical level is the daemon's (15 %), or the warning level where that is higher. ``--apply``
writes the levels into the card of the model and of the model for after its in-flight baseline
(``alert_levels``, ``monitor.model.infer.ModelMeta``), which the daemon and ``fdi-train
evaluate`` then use (``DecisionConfig.for_model``); the weights are not touched. The sweep's every
row is in ``FILE``: false alarms, detections and delays per (``smooth_s``, level).
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.decision import DecisionConfig
from monitor.errors import FdiError
from monitor.model.baseline import BaselineConfig
from monitor.model.infer import Model
from training.dataset import FlightLabel, list_flights
from training.evaluate import (
    Alerts,
    InFlightTally,
    Judge,
    Selection,
    calibration_for,
    load_model,
    make_judge,
    published_series,
    tally_alerts,
)
from training.fleet import iter_log_windows
from training.heldout import describe, seen_by

log = logging.getLogger(__name__)

SMOOTH_GRID = (1.0, 3.0, 5.0, 10.0)
LEVEL_GRID = tuple(round(0.05 + 0.005 * i, 3) for i in range(41))  # 5 % to 25 %
MARGIN = 0.01


@dataclass
class Flight:
    """One validation flight's windows, read once for every point of the sweep."""

    lab: FlightLabel
    tl: Any
    x: npt.NDArray[np.float32]
    t_end: npt.NDArray[np.float64]


@dataclass(frozen=True)
class Row:
    """The rule at one (``smooth_s``, warning level) on the validation flights."""

    smooth_s: float
    warning: float
    false_alarms: int  # alerts on healthy flights
    pre_onset: int  # flights with an alert before their fault's onset
    detected: int
    faults: int
    median_delay_s: float | None
    healthy_h: float  # hours of healthy flight judged

    @property
    def quiet(self) -> bool:
        return self.false_alarms == 0 and self.pre_onset == 0


def validation_flights(model: Model, data_dir: Path) -> list[FlightLabel]:
    """The flights of ``data_dir`` that the model's card names as its validation flights."""
    names = set(model.meta.val_flights)
    if not names:
        raise FdiError(f"{model.meta.name} records no validation flights")
    flights = [lab for lab in list_flights(data_dir) if lab.name in names]
    if not flights:
        raise FdiError(f"{data_dir} holds none of {model.meta.name}'s validation flights")
    return flights


def validation_judge(
    model_path: str | Path,
    data_dir: Path,
    decision: DecisionConfig,
    threads: int,
    in_flight_model: str | None,
    healthy: Sequence[str | Path] = (),
    in_flight_baseline: BaselineConfig | None = None,
) -> tuple[Judge, list[Flight]]:
    """The daemon's judge of the model (``decision``'s averaging, its in-flight model as given,
    the daemon's in-flight baseline unless ``in_flight_baseline`` says otherwise) and the model's
    validation flights in ``data_dir``, with the ``healthy`` ones, read."""
    model = load_model(model_path, threads, True)
    flights = validation_flights(model, data_dir) + extra_healthy_flights(model, healthy)
    sel = Selection(flights, "flight", False, {"check": "validation flights"})
    j = make_judge(
        model_path, model, sel, None, None, decision, threads, in_flight_baseline, in_flight_model
    )
    return j, read_flights(j, flights)


def judged_flights(
    j: Judge, read: Sequence[Flight], data_dir: Path, healthy: Sequence[str | Path]
) -> str:
    """The flights a choice was made on, for its ``chosen_on``: "N validation flights of DATA",
    and "M healthy flights of DIR, ..." for the ``healthy`` ones."""
    n_val = len(set(j.model.meta.val_flights).intersection(f.lab.name for f in read))
    extra = len(read) - n_val
    more = f" and {extra} healthy flights of {', '.join(Path(h).name for h in healthy)}"
    return f"{n_val} validation flights of {data_dir.name}{more if extra else ''}"


def extra_healthy_flights(model: Model, dirs: Sequence[str | Path]) -> list[FlightLabel]:
    """The flights of ``dirs`` (module doc): every one healthy, none the card names (by name or
    by its log's hash)."""
    flights = [lab for d in dirs for lab in list_flights(Path(d))]
    damaged = [lab.name for lab in flights if not lab.healthy]
    if damaged:
        raise FdiError(f"--healthy holds damaged flights: {', '.join(damaged[:5])}")
    seen = seen_by(flights, model.meta.train_flights, model.meta.val_flights)
    if seen:
        raise FdiError(f"--healthy holds flights {model.meta.name} has seen: {describe(seen)}")
    return flights


def read_flights(j: Judge, flights: Sequence[FlightLabel]) -> list[Flight]:
    """Each flight's windows at stride 1; an unreadable flight is logged and left out."""
    out: list[Flight] = []
    paths = [f.log_path for f in flights]
    for lab, windows in zip(flights, iter_log_windows(paths, j.cfg), strict=True):
        try:
            tl, w = windows.get()
        except FdiError as exc:
            log.warning("%s skipped: %s", lab.name, exc)
            continue
        if len(w):
            out.append(Flight(lab, tl, w.x, np.asarray(w.t_end_s, np.float64)))
    if not out:
        raise FdiError("no validation flight could be read")
    return out


def published(j: Judge, flights: Sequence[Flight]) -> list[npt.NDArray[np.float32]]:
    """What the daemon publishes on each flight (severity, (N, R)) with ``j``'s averaging."""
    tally = InFlightTally()
    return [
        published_series(j, f.lab.name, f.tl, f.x, f.t_end, calibration_for(j.cals, f.lab), tally)[
            0
        ][0]
        for f in flights
    ]


def rule_row(
    decision: DecisionConfig,
    flights: Sequence[Flight],
    series: Sequence[npt.NDArray[np.float32]],
    rate_hz: float,
) -> Row:
    a = Alerts()
    for f, sev in zip(flights, series, strict=True):
        tally_alerts(decision, f.lab, f.t_end, sev, rate_hz, a)
    return Row(
        decision.smooth_s,
        decision.warning_severity,
        a.false_alarms,
        len(set(a.pre_onset)),
        len(a.delays),
        a.n_faults,
        float(np.median(a.delays)) if a.delays else None,
        a.healthy_s / 3600.0,
    )


def sweep(
    j: Judge,
    flights: Sequence[Flight],
    smooths: Sequence[float],
    levels: Sequence[float],
) -> list[Row]:
    rows: list[Row] = []
    for s in smooths:
        series = published(replace(j, decision=replace(j.decision, smooth_s=s)), flights)
        for w in levels:
            rule = j.decision.with_levels(warning_severity=w, smooth_s=s)
            rows.append(rule_row(rule, flights, series, j.model.meta.rate_hz))
        log.info("smooth_s %g: %s", s, quiet_level([r for r in rows if r.smooth_s == s]))
    return rows


def quiet_level(rows: Sequence[Row]) -> float | None:
    """The smallest level of ``rows`` (one ``smooth_s``) from which every higher one is quiet."""
    level = None
    for r in sorted(rows, key=lambda r: -r.warning):
        if not r.quiet:
            break
        level = r.warning
    return level


def choose(
    rows: Sequence[Row], margin: float, default: DecisionConfig | None = None
) -> tuple[Row, float]:
    """The chosen row (its ``smooth_s`` and warning level) and its quiet level (module doc);
    where the ``default`` rule is itself quiet, its row: the levels are only ever raised."""
    d = default or DecisionConfig()
    at_default = [r for r in rows if r.smooth_s == d.smooth_s]
    quiet_default = quiet_level(at_default)
    if quiet_default is not None and quiet_default <= d.warning_severity + 1e-9:
        row = min(
            (r for r in at_default if r.warning >= d.warning_severity - 1e-9),
            key=lambda r: r.warning,
        )
        return row, quiet_default
    best: tuple[tuple[float, ...], Row, float] | None = None
    for s in sorted({r.smooth_s for r in rows}):
        mine = [r for r in rows if r.smooth_s == s]
        quiet = quiet_level(mine)
        if quiet is None:
            continue
        target = quiet + margin
        at = [r for r in mine if r.warning >= target - 1e-9]
        row = min(at, key=lambda r: r.warning) if at else max(mine, key=lambda r: r.warning)
        delay = row.median_delay_s if row.median_delay_s is not None else float("inf")
        key = (-row.detected, delay, s)
        if best is None or key < best[0]:
            best = (key, row, quiet)
    if best is None:
        raise FdiError("no level of the grid is quiet on the validation flights")
    return best[1], best[2]


def alert_levels(
    model_path: str | Path,
    data_dir: str | Path,
    in_flight_model: str | None = "auto",
    smooths: Sequence[float] = SMOOTH_GRID,
    levels: Sequence[float] = LEVEL_GRID,
    margin: float = MARGIN,
    threads: int = 2,
    healthy: Sequence[str | Path] = (),
    in_flight_baseline: BaselineConfig | None = None,
) -> dict[str, Any]:
    """The sweep and the chosen levels (module doc), as the JSON ``FILE`` holds them;
    ``in_flight_baseline``: the daemon's default unless given (``enabled`` for an RPM model
    with a model for after the baseline)."""
    d = Path(data_dir)
    j, read = validation_judge(
        model_path,
        d,
        DecisionConfig(from_model=False),
        threads,
        in_flight_model,
        healthy,
        in_flight_baseline,
    )
    rows = sweep(j, read, smooths, levels)
    row, quiet = choose(rows, margin)
    chosen = {
        "warning_severity": row.warning,
        "critical_severity": max(DecisionConfig().critical_severity, row.warning),
        "smooth_s": row.smooth_s,
        "chosen_on": (
            f"{judged_flights(j, read, d, healthy)} ({row.healthy_h:.2f} h "
            f"healthy, {row.faults} faults of 5 % and more): quiet from "
            f"{quiet:.3f}, plus a margin of {margin:g} (training.alertlevels)"
        ),
        "validation_detected": f"{row.detected} of {row.faults}",
        "validation_median_delay_s": row.median_delay_s,
    }
    return {
        "model": str(model_path),
        "in_flight_model": j.after_path,
        "data": str(d),
        "alert_levels": chosen,
        "sweep": [r.__dict__ | {"quiet": r.quiet} for r in rows],
    }


def apply(paths: Sequence[str | Path], levels: dict[str, Any]) -> None:
    """Write ``levels`` into the card of each model file (embedded and sidecar)."""
    from training.onnx_meta import write_card  # the train extra (onnx)

    for p in paths:
        write_card(p, alert_levels=levels)


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("monitor.model.baseline").setLevel(logging.WARNING)  # one line a flight
    parser = argparse.ArgumentParser(prog="python -m training.alertlevels", description=__doc__)
    parser.add_argument("--model", required=True, help="models/NAME.onnx")
    parser.add_argument("--data", required=True, help="the model's data (its validation flights)")
    parser.add_argument("--out", required=True, help="the sweep and the chosen levels (JSON)")
    parser.add_argument(
        "--in-flight-model", default="auto", help="auto (as the daemon picks it), none, or a file"
    )
    parser.add_argument("--smooth-s", default=",".join(f"{v:g}" for v in SMOOTH_GRID))
    parser.add_argument(
        "--healthy",
        action="append",
        default=[],
        metavar="DIR",
        help="more healthy flights for the sweep, none the model trained, validated or is tested on",
    )
    parser.add_argument(
        "--in-flight-baseline",
        choices=("auto", "on"),
        default="auto",
        help="auto (the daemon's default: for a motor-output model) or on (every model)",
    )
    parser.add_argument("--margin", type=float, default=MARGIN)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--apply", action="store_true", help="write the levels into the model cards"
    )
    args = parser.parse_args(argv)
    after = None if args.in_flight_model == "none" else args.in_flight_model
    res = alert_levels(
        args.model,
        args.data,
        after,
        _floats(args.smooth_s),
        margin=args.margin,
        threads=args.threads,
        healthy=args.healthy,
        in_flight_baseline=BaselineConfig(enabled=True)
        if args.in_flight_baseline == "on"
        else None,
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res["alert_levels"], indent=1))
    if args.apply:
        apply([p for p in (args.model, res["in_flight_model"]) if p], res["alert_levels"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
