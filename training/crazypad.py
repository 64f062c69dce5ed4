"""A method check on real flights: CrazyPAD, a Crazyflie 2.1 with a cut propeller on motor M3.

    fdi-train crazypad --data ../shared/data/fault_datasets/crazypad --out reports/crazypad

The shipped models read a hexacopter's rotor channels; no real hexacopter flights with labelled
rotor damage are at hand. CrazyPAD (``../shared/data/fault_datasets/crazypad/SOURCES.md``: MIT,
Masalimov et al., Data 2024) has real flights of one nano-quadcopter, healthy and with one blade
of motor M3's propeller shortened by 1, 2 or 3 mm (about 4, 9 and 13 % of its radius), and the
motor commands it flew with. That checks the physical premise under the product on a real
vehicle, without a network: a damaged rotor shows as a rise in its motor-output share, and a
vehicle's own trim is as large as that rise, so the share must be read against the vehicle's
healthy baseline (``monitor.calibrate``). The same code computes the shares here: each flight's
log share of the motor commands over its steady hover (``monitor.calibrate.effort_log_share``),
baselines from healthy flights combined by their median (``combine_log_shares``).

A flight's deviation is its log share less a baseline's, in percent of effort, under four
baselines:

* ``uncalibrated``: none (a symmetric vehicle);
* ``series``: the median of the other healthy flights of the same experiment series (E8 or E9,
  two sessions of the dataset), as ``fdi-monitor calibrate`` on several healthy flights;
* ``one_flight``: one other healthy flight of the same series, every choice in turn, as protocol
  (f)'s calibration from one flight;
* ``other_series``: the healthy flights of the other series (a baseline from another session).

Scored per cut size: isolation (the rotor with the largest deviation is M3), M3's deviation, and
separation (M3's deviation above the largest deviation of every healthy flight under the same
baseline, that is, detected at a threshold no healthy flight reaches). With 12 healthy and 15 cut
flights these are descriptions of one vehicle, not rates to quote to a decimal.

The steady hover rows (``SteadyHover``): airborne (height and every motor command above a floor),
slow (speed) and level (roll; the motor log holds no pitch or body rates). Rows that do not parse
are counted and skipped; a file without a needed column is an error naming it.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.calibrate import combine_log_shares, effort_log_share
from monitor.errors import FdiError

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

# folder under motor_data/ -> length cut from one blade of M3's propeller, mm
CUTS_MM = {
    "normal_flight": 0.0,
    "cut_propeller_M3_1mm": 1.0,
    "cut_propeller_M3_2mm": 2.0,
    "cut_propeller_M3_3mm": 3.0,
}
FAULTY_MOTOR = 3  # 1-based, Crazyflie numbering
MOTORS = ("motor.m1", "motor.m2", "motor.m3", "motor.m4")  # motor power command, 0-65535
SPEED = ("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz")
HEIGHT = "stateEstimate.z"
ROLL = "stateEstimate.roll"  # degrees
MODES = ("uncalibrated", "series", "one_flight", "other_series")


@dataclass(frozen=True)
class SteadyHover:
    """What counts as a steady hover row (100 Hz)."""

    min_height_m: float = 0.2
    min_command: float = 6553.5  # every motor above 10 % of full command: airborne
    max_speed_mps: float = 0.1
    max_roll_deg: float = 5.7  # monitor.calibrate.SteadyLimits' 0.10 rad tilt
    min_rows: int = 100  # 1 s; fewer: the flight has no share


@dataclass(frozen=True)
class Flight:
    name: str  # folder/file stem
    series: str  # "E8" | "E9"
    cut_mm: float
    n_rows: int
    n_skipped: int  # rows that did not parse
    n_steady: int
    log_share: FloatArray | None  # (4,), None with fewer than min_rows steady rows


def read_flight(path: Path, cut_mm: float, limits: SteadyHover = SteadyHover()) -> Flight:
    """One CrazyPAD ``motor_data`` CSV (plain or gzip'ed) to its steady-hover log share."""
    opener = gzip.open if path.suffix == ".gz" else open
    stem = path.name.split(".")[0]
    m = re.match(r"(E\d+)_", stem)
    if m is None:
        raise FdiError(f"{path}: file name does not start with a series (E8_..., E9_...)")
    with opener(path, "rt", newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise FdiError(f"{path}: empty file")
        col = {name.strip(): i for i, name in enumerate(header)}
        want = (*MOTORS, *SPEED, HEIGHT, ROLL)
        missing = [c for c in want if c not in col]
        if missing:
            raise FdiError(f"{path}: no column {', '.join(missing)} (a motor_data file?)")
        idx = [col[c] for c in want]
        rows: list[list[float]] = []
        skipped = 0
        for row in reader:
            try:
                vals = [float(row[i]) for i in idx]
            except (IndexError, ValueError):
                skipped += 1
                continue
            if not all(math.isfinite(v) for v in vals):
                skipped += 1
                continue
            rows.append(vals)
    if skipped:
        log.warning("%s: %d rows skipped (unparsable or not finite)", path, skipped)
    a = np.asarray(rows, dtype=np.float64).reshape(-1, len(want))
    motors, speed, height, roll = a[:, :4], a[:, 4:7], a[:, 7], a[:, 8]
    steady = (
        (height >= limits.min_height_m)
        & np.all(motors >= limits.min_command, axis=1)
        & (np.linalg.norm(speed, axis=1) <= limits.max_speed_mps)
        & (np.abs(roll) <= limits.max_roll_deg)
    )
    n_steady = int(steady.sum())
    share = effort_log_share(motors[steady]) if n_steady >= limits.min_rows else None
    if share is None:
        log.warning("%s: %d steady rows (< %d), no share", path, n_steady, limits.min_rows)
    return Flight(
        name=f"{path.parent.name}/{stem}",
        series=m.group(1),
        cut_mm=cut_mm,
        n_rows=int(a.shape[0]),
        n_skipped=skipped,
        n_steady=n_steady,
        log_share=share,
    )


def load(root: Path, limits: SteadyHover = SteadyHover()) -> list[Flight]:
    """Every flight under ``root/motor_data/<folder>/`` of the folders in ``CUTS_MM``."""
    base = root / "motor_data"
    if not base.is_dir():
        raise FdiError(f"{root}: no motor_data/ folder (the CrazyPAD subset, see its SOURCES.md)")
    flights = [
        read_flight(p, cut, limits)
        for folder, cut in CUTS_MM.items()
        for p in sorted((base / folder).glob("*.csv*"))
    ]
    if not any(f.cut_mm == 0.0 for f in flights) or not any(f.cut_mm > 0.0 for f in flights):
        raise FdiError(f"{base}: needs both healthy (normal_flight/) and cut flights")
    return flights


def _baselines(flight: Flight, healthy: Sequence[Flight], mode: str) -> list[FloatArray]:
    """The baselines ``flight`` is read against under ``mode`` (several for ``one_flight``)."""
    r = len(MOTORS)
    if mode == "uncalibrated":
        return [np.zeros(r)]
    same = [h for h in healthy if h.series == flight.series and h.name != flight.name]
    other = [h for h in healthy if h.series != flight.series]
    pool = other if mode == "other_series" else same
    shares = [h.log_share for h in pool if h.log_share is not None]
    if not shares:
        return []
    if mode == "one_flight":
        return [s - s.mean() for s in shares]
    return [combine_log_shares(shares)[0]]


def deviations(flights: Sequence[Flight], mode: str) -> list[tuple[Flight, FloatArray]]:
    """(flight, deviation in percent (4,)) for every flight with a share and every baseline."""
    if mode not in MODES:
        raise FdiError(f"baseline mode {mode!r}; choose one of {', '.join(MODES)}")
    healthy = [f for f in flights if f.cut_mm == 0.0]
    out = []
    for f in flights:
        if f.log_share is None:
            continue
        for base in _baselines(f, healthy, mode):
            out.append((f, 100.0 * (f.log_share - base)))
    return out


def score(flights: Sequence[Flight]) -> dict[str, Any]:
    """Per baseline mode and cut size: isolation, M3's deviation, separation from healthy."""
    k = FAULTY_MOTOR - 1
    cuts = sorted({f.cut_mm for f in flights})
    result: dict[str, Any] = {}
    for mode in MODES:
        devs = deviations(flights, mode)
        healthy_max = [float(d.max()) for f, d in devs if f.cut_mm == 0.0]
        ceiling = max(healthy_max) if healthy_max else math.nan
        per_cut: dict[str, Any] = {}
        for cut in cuts:
            pairs = [(f, d) for f, d in devs if f.cut_mm == cut]
            if not pairs:
                continue
            ds = [d for _, d in pairs]
            m3 = np.array([d[k] for d in ds])
            per_cut[f"{cut:g}mm"] = {
                "n": len(ds),
                "isolation_m3_pct": round(100.0 * float(np.mean([d.argmax() == k for d in ds])), 1),
                "m3_deviation_pct": {
                    "mean": round(float(m3.mean()), 2),
                    "min": round(float(m3.min()), 2),
                    "max": round(float(m3.max()), 2),
                },
                "largest_deviation_pct_median": round(float(np.median([d.max() for d in ds])), 2),
                "separated_pct": None
                if cut == 0.0
                else round(100.0 * float(np.mean(m3 > ceiling)), 1),
                "by_series": {
                    series: {
                        "n": int(sum(f.series == series for f, _ in pairs)),
                        "isolation_m3_pct": round(
                            100.0
                            * float(
                                np.mean([d.argmax() == k for f, d in pairs if f.series == series])
                            ),
                            1,
                        ),
                        "m3_deviation_pct_mean": round(
                            float(np.mean([d[k] for f, d in pairs if f.series == series])), 2
                        ),
                    }
                    for series in sorted({f.series for f, _ in pairs})
                },
            }
        result[mode] = {"healthy_largest_deviation_pct_max": round(ceiling, 2), "cuts": per_cut}
    return result


def summarise(flights: Sequence[Flight], limits: SteadyHover) -> dict[str, Any]:
    return {
        "dataset": "CrazyPAD motor_data (Crazyflie 2.1, one blade of M3's propeller cut)",
        "faulty_motor": FAULTY_MOTOR,
        "limits": limits.__dict__,
        "n_flights": len(flights),
        "n_flights_with_share": sum(f.log_share is not None for f in flights),
        "n_rows_skipped": sum(f.n_skipped for f in flights),
        "flights": [
            {
                "name": f.name,
                "series": f.series,
                "cut_mm": f.cut_mm,
                "n_rows": f.n_rows,
                "n_steady": f.n_steady,
                "log_share_pct": None
                if f.log_share is None
                else [round(100.0 * float(v), 2) for v in f.log_share],
            }
            for f in flights
        ],
        "healthy_spread_pct": healthy_spread(flights),
        "modes": score(flights),
    }


def healthy_spread(flights: Sequence[Flight]) -> dict[str, list[float]]:
    """Per series, the flight-to-flight std of the healthy flights' log shares (M1..M4), percent:
    how far the vehicle's own trim moves between healthy flights of one session."""
    out = {}
    for series in sorted({f.series for f in flights}):
        shares = [
            f.log_share
            for f in flights
            if f.series == series and f.cut_mm == 0.0 and f.log_share is not None
        ]
        if len(shares) > 1:
            out[series] = [round(100.0 * float(v), 2) for v in combine_log_shares(shares)[1]]
    return out


def report_md(metrics: dict[str, Any]) -> str:
    lines = [
        "# CrazyPAD: motor-output shares of a real quadcopter with a cut propeller",
        "",
        f"{metrics['n_flights']} flights ({metrics['n_flights_with_share']} with a steady "
        f"hover share), {metrics['n_rows_skipped']} rows skipped. Deviation: a flight's log "
        "share of the motor commands less the baseline's, percent of effort.",
        "",
        "| baseline | cut | flights | M3 named | M3 deviation mean (min..max) | above every healthy |",
        "|---|---|---|---|---|---|",
    ]
    for mode, m in metrics["modes"].items():
        for cut, c in m["cuts"].items():
            d = c["m3_deviation_pct"]
            sep = "-" if c["separated_pct"] is None else f"{c['separated_pct']:.0f} %"
            lines.append(
                f"| {mode} | {cut} | {c['n']} | {c['isolation_m3_pct']:.0f} % | "
                f"{d['mean']:+.1f} ({d['min']:+.1f}..{d['max']:+.1f}) | {sep} |"
            )
        lines.append(
            f"| {mode} | healthy largest deviation, max | | | "
            f"{m['healthy_largest_deviation_pct_max']:+.1f} | |"
        )
    lines += ["", "Healthy flight-to-flight spread of the log shares (std, %, M1..M4):"]
    for series, sd in metrics["healthy_spread_pct"].items():
        lines.append(f"- {series}: " + " ".join(f"{v:.1f}" for v in sd))
    lines += ["", "| flight | steady rows | log share % (M1..M4) |", "|---|---|---|"]
    for f in metrics["flights"]:
        share = (
            "-" if f["log_share_pct"] is None else " ".join(f"{v:+.1f}" for v in f["log_share_pct"])
        )
        lines.append(f"| {f['name']} | {f['n_steady']} | {share} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train crazypad", description=__doc__.split("\n")[0])
    parser.add_argument("--data", required=True, help="the CrazyPAD folder (with motor_data/)")
    parser.add_argument("--out", required=True, help="report folder (metrics.json, report.md)")
    args = parser.parse_args(argv)
    limits = SteadyHover()
    metrics = summarise(load(Path(args.data), limits), limits)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (out / "report.md").write_text(report_md(metrics))
    print(report_md(metrics))
    return 0
