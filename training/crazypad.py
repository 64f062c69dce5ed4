"""A method check on real flights: CrazyPAD, a Crazyflie 2.1 with a cut propeller on motor M3.

    fdi-train crazypad --data ../shared/data/fault_datasets/crazypad --out reports/crazypad

The shipped models read a hexacopter's rotor channels; no real hexacopter flights with labelled
rotor damage are at hand. CrazyPAD (``../shared/data/fault_datasets/crazypad/SOURCES.md``: MIT,
Masalimov et al., Data 2024) has real flights of one nano-quadcopter, healthy and with one blade
of motor M3's propeller shortened by 1, 2 or 3 mm (about 4, 9 and 13 % of its radius), and the
motor commands it flew with. That checks the physical premise under the product on a real
vehicle, without a network: a damaged rotor shows as a rise in its motor-output share, and a
vehicle's own trim is as large as that rise, so the share must be read against the vehicle's
healthy baseline (``monitor.model.calibrate``). The same code computes the shares here: each flight's
log share of the motor commands over its steady hover (``monitor.model.calibrate.effort_log_share``),
baselines from healthy flights combined by their median (``combine_log_shares``).

A flight's deviation is its log share less a baseline's, in percent of effort, under four
baselines:

* ``uncalibrated``: none (a symmetric vehicle);
* ``series``: the median of the other healthy flights of the same experiment series (E8 or E9,
  two sessions of the dataset), as ``fdi-monitor calibrate`` on several healthy flights;
* ``one_flight``: one other healthy flight of the same series, every choice in turn, as protocol
  (f)'s calibration from one flight;
* ``other_series``: the healthy flights of the other series (a baseline from another session).

The deviation's spin-group component (its mean over M3's spin group, M1 and M3, less the other
pair's) is scored beside M3's own: a blade-tip loss costs more torque than thrust, so the
controller answers it with a yaw demand toward the damaged rotor's spin direction, which a CG
shift does not make. ``controller_data`` (other flights: the logger recorded one set of
variables at a time) logs that demand directly: each flight's steady-hover median of the attitude
controller's yaw output over its thrust command, read against the session's healthy flights.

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

from monitor.errors import FdiError
from monitor.model.calibrate import combine_log_shares, effort_log_share, spin_component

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
# M1 and M3 (one diagonal) spin one way, M2 and M4 the other
SPIN = np.array([1.0, -1.0, 1.0, -1.0])
CONTROLLER = (
    "controller.cmd_thrust",
    "controller.cmd_yaw",
    HEIGHT,
    "controller.r_roll",
    "controller.r_pitch",
    "controller.r_yaw",
)
MODES = ("uncalibrated", "series", "one_flight", "other_series")


@dataclass(frozen=True)
class SteadyHover:
    """What counts as a steady hover row (100 Hz)."""

    min_height_m: float = 0.2
    min_command: float = 6553.5  # every motor above 10 % of full command: airborne
    max_speed_mps: float = 0.1
    max_roll_deg: float = 5.7  # monitor.model.calibrate.SteadyLimits' 0.10 rad tilt
    max_rate_radps: float = 0.15  # body rates (controller_data only), as SteadyLimits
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


@dataclass(frozen=True)
class YawFlight:
    """A ``controller_data`` flight (other flights than ``motor_data``'s: the logger recorded one
    set of variables at a time)."""

    name: str
    series: str
    cut_mm: float
    n_rows: int
    n_skipped: int
    n_steady: int
    yaw_pct: float | None  # steady-hover median of cmd_yaw / cmd_thrust, percent


def read_csv(path: Path, want: Sequence[str]) -> tuple[str, FloatArray, int]:
    """A CrazyPAD CSV (plain or gzip'ed) -> (series, the ``want`` columns (n, k), rows skipped).
    Rows that do not parse or hold a non-finite value are counted and skipped."""
    stem = path.name.split(".")[0]
    m = re.match(r"(E\d+)_", stem)
    if m is None:
        raise FdiError(f"{path}: file name does not start with a series (E8_..., E9_...)")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise FdiError(f"{path}: empty file")
        col = {name.strip(): i for i, name in enumerate(header)}
        missing = [c for c in want if c not in col]
        if missing:
            raise FdiError(f"{path}: no column {', '.join(missing)}")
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
    return m.group(1), np.asarray(rows, dtype=np.float64).reshape(-1, len(want)), skipped


def read_flight(path: Path, cut_mm: float, limits: SteadyHover = SteadyHover()) -> Flight:
    """One CrazyPAD ``motor_data`` CSV to its steady-hover log share."""
    series, a, skipped = read_csv(path, (*MOTORS, *SPEED, HEIGHT, ROLL))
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
    return Flight(**_common(path, series, cut_mm, a, skipped, n_steady), log_share=share)


def read_controller_flight(
    path: Path, cut_mm: float, limits: SteadyHover = SteadyHover()
) -> YawFlight:
    """One CrazyPAD ``controller_data`` CSV to its steady-hover yaw demand: the median of the
    attitude controller's yaw output over its thrust command, percent."""
    series, a, skipped = read_csv(path, CONTROLLER)
    thrust, yaw, height, rates = a[:, 0], a[:, 1], a[:, 2], a[:, 3:6]
    steady = (
        (height >= limits.min_height_m)
        & (thrust >= limits.min_command)
        & (np.abs(rates).max(axis=1, initial=0.0) <= limits.max_rate_radps)
    )
    n_steady = int(steady.sum())
    demand = (
        float(100.0 * np.median(yaw[steady] / thrust[steady]))
        if n_steady >= limits.min_rows
        else None
    )
    if demand is None:
        log.warning("%s: %d steady rows (< %d), no yaw demand", path, n_steady, limits.min_rows)
    return YawFlight(**_common(path, series, cut_mm, a, skipped, n_steady), yaw_pct=demand)


def _named(deviations: Sequence[FloatArray], k: int) -> float:
    """% of deviations whose largest entry is motor ``k`` (0-based)."""
    return round(100.0 * float(np.mean([d.argmax() == k for d in deviations])), 1)


def _by_series(pairs: Sequence[tuple[Flight, FloatArray]]) -> dict[str, list[FloatArray]]:
    out: dict[str, list[FloatArray]] = {}
    for f, d in pairs:
        out.setdefault(f.series, []).append(d)
    return dict(sorted(out.items()))


def _spread(values: FloatArray) -> dict[str, float]:
    return {
        k: round(float(f(values)), 2)
        for k, f in (("mean", np.mean), ("min", np.min), ("max", np.max))
    }


def _common(
    path: Path, series: str, cut_mm: float, rows: FloatArray, skipped: int, n_steady: int
) -> dict[str, Any]:
    """The fields ``Flight`` and ``YawFlight`` share."""
    return {
        "name": f"{path.parent.name}/{path.name.split('.')[0]}",
        "series": series,
        "cut_mm": cut_mm,
        "n_rows": int(rows.shape[0]),
        "n_skipped": skipped,
        "n_steady": n_steady,
    }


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


def load_controller(root: Path, limits: SteadyHover = SteadyHover()) -> list[YawFlight]:
    """Every flight under ``root/controller_data/<folder>/``; none when that folder is absent."""
    base = root / "controller_data"
    if not base.is_dir():
        log.warning("%s: no controller_data/ folder, no yaw-demand check", root)
        return []
    return [
        read_controller_flight(p, cut, limits)
        for folder, cut in CUTS_MM.items()
        for p in sorted((base / folder).glob("*.csv*"))
    ]


def group_component(deviation: FloatArray) -> float:
    """The part of a deviation (4,) shared by M3's spin group: the mean over the motors that
    spin as M3 less the mean over the others (a yaw demand, which a CG shift does not make)."""
    return spin_component(deviation, SPIN * SPIN[FAULTY_MOTOR - 1])


def score_yaw(flights: Sequence[YawFlight]) -> dict[str, Any]:
    """The controller's steady yaw demand against the healthy flights of the same series: per cut
    size its rise over their median and the share of flights above every one of them (a healthy
    flight is read against the other healthy flights)."""
    out: dict[str, Any] = {}
    rows: dict[float, list[tuple[float, bool]]] = {}
    healthy_range: dict[str, list[float]] = {}
    for f in flights:
        if f.yaw_pct is None:
            continue
        ref = [
            h.yaw_pct
            for h in flights
            if h.series == f.series
            and h.cut_mm == 0.0
            and h.name != f.name
            and h.yaw_pct is not None
        ]
        if not ref:
            continue
        rows.setdefault(f.cut_mm, []).append(
            (f.yaw_pct - float(np.median(ref)), f.yaw_pct > max(ref))
        )
        if f.cut_mm == 0.0:
            healthy_range.setdefault(f.series, []).append(f.yaw_pct)
    for cut in sorted(rows):
        dev = np.array([d for d, _ in rows[cut]])
        out[f"{cut:g}mm"] = {
            "n": int(dev.size),
            "rise_pct": _spread(dev),
            "above_every_healthy_pct": None
            if cut == 0.0
            else round(100.0 * float(np.mean([a for _, a in rows[cut]])), 1),
        }
    return {
        "healthy_yaw_pct": {
            k: [round(min(v), 2), round(max(v), 2)] for k, v in sorted(healthy_range.items())
        },
        "cuts": out,
    }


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
        healthy_group = [group_component(d) for f, d in devs if f.cut_mm == 0.0]
        group_ceiling = max(healthy_group) if healthy_group else math.nan
        per_cut: dict[str, Any] = {}
        for cut in cuts:
            pairs = [(f, d) for f, d in devs if f.cut_mm == cut]
            if not pairs:
                continue
            ds = [d for _, d in pairs]
            m3 = np.array([d[k] for d in ds])
            group = np.array([group_component(d) for d in ds])
            per_cut[f"{cut:g}mm"] = {
                "n": len(ds),
                "isolation_m3_pct": _named(ds, k),
                "m3_deviation_pct": _spread(m3),
                "largest_deviation_pct_median": round(float(np.median([d.max() for d in ds])), 2),
                "group_component_pct": _spread(group),
                "group_separated_pct": None
                if cut == 0.0
                else round(100.0 * float(np.mean(group > group_ceiling)), 1),
                "separated_pct": None
                if cut == 0.0
                else round(100.0 * float(np.mean(m3 > ceiling)), 1),
                "by_series": {
                    series: {
                        "n": len(sub),
                        "isolation_m3_pct": _named(sub, k),
                        "m3_deviation_pct_mean": round(float(np.mean([d[k] for d in sub])), 2),
                    }
                    for series, sub in _by_series(pairs).items()
                },
            }
        result[mode] = {
            "healthy_largest_deviation_pct_max": round(ceiling, 2),
            "healthy_group_component_pct_max": round(group_ceiling, 2),
            "cuts": per_cut,
        }
    return result


def summarise(
    flights: Sequence[Flight], limits: SteadyHover, yaw_flights: Sequence[YawFlight] = ()
) -> dict[str, Any]:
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
        "controller_yaw": {
            "n_flights": len(yaw_flights),
            "n_rows_skipped": sum(f.n_skipped for f in yaw_flights),
            "flights": [
                {
                    "name": f.name,
                    "series": f.series,
                    "cut_mm": f.cut_mm,
                    "n_steady": f.n_steady,
                    "yaw_pct": None if f.yaw_pct is None else round(f.yaw_pct, 2),
                }
                for f in yaw_flights
            ],
            **score_yaw(yaw_flights),
        },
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
        "Spin group: the deviation's mean over M3's spin group (M1, M3) less the other's.",
        "",
        "| baseline | cut | flights | M3 named | M3 deviation mean (min..max) | above every "
        "healthy | spin group mean (min..max) | above every healthy |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mode, m in metrics["modes"].items():
        for cut, c in m["cuts"].items():
            d, g = c["m3_deviation_pct"], c["group_component_pct"]
            sep = "-" if c["separated_pct"] is None else f"{c['separated_pct']:.0f} %"
            gsep = "-" if c["group_separated_pct"] is None else f"{c['group_separated_pct']:.0f} %"
            lines.append(
                f"| {mode} | {cut} | {c['n']} | {c['isolation_m3_pct']:.0f} % | "
                f"{d['mean']:+.1f} ({d['min']:+.1f}..{d['max']:+.1f}) | {sep} | "
                f"{g['mean']:+.1f} ({g['min']:+.1f}..{g['max']:+.1f}) | {gsep} |"
            )
        lines.append(
            f"| {mode} | healthy, max | | | {m['healthy_largest_deviation_pct_max']:+.1f} | | "
            f"{m['healthy_group_component_pct_max']:+.1f} | |"
        )
    y = metrics["controller_yaw"]
    if y["n_flights"]:
        lines += [
            "",
            f"Controller yaw demand (`controller_data`, {y['n_flights']} other flights; "
            "cmd_yaw / cmd_thrust, percent), against the healthy flights of the same series: "
            "healthy ranges "
            + ", ".join(f"{k} {lo:+.1f}..{hi:+.1f}" for k, (lo, hi) in y["healthy_yaw_pct"].items())
            + ".",
            "",
            "| cut | flights | rise over the healthy median, mean (min..max) | above every healthy |",
            "|---|---|---|---|",
        ]
        for cut, c in y["cuts"].items():
            r = c["rise_pct"]
            above = c["above_every_healthy_pct"]
            lines.append(
                f"| {cut} | {c['n']} | {r['mean']:+.1f} ({r['min']:+.1f}..{r['max']:+.1f}) | "
                + ("-" if above is None else f"{above:.0f} %")
                + " |"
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
    root = Path(args.data)
    metrics = summarise(load(root, limits), limits, load_controller(root, limits))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (out / "report.md").write_text(report_md(metrics))
    print(report_md(metrics))
    return 0
