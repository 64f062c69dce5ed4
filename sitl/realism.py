"""``fdi-sitl realism``: the statistics that tell a simulated log from a real one, on hover segments.

    fdi-sitl realism REAL_LOG[@END_S]... [--sim DIR]... --out DIR

Real and simulated logs go through the same code (``log_stats``): hover segments (horizontal speed
< 0.5 m/s, vertical < 0.3 m/s, more than 1 m above the lowest point of the log, at least 12 s long,
2 s trimmed at each end; from EKF core 0's XKF1, or NKF1), and on them:

- RCOU: per-motor standard deviation and mean step-to-step change (us), the share of each motor's
  variance above 1 Hz, and the healthy spread (max - min of the motors' mean outputs);
- RCOU wander: each motor's output less the motors' mean, averaged over consecutive 10 s blocks;
  the rms of those block means about their segment's mean (us), on segments of two blocks or
  more (the slow moments that move a motor's share of the effort);
- RATE roll/pitch and yaw standard deviation, roll rms in the 3.5-5 Hz band (deg/s);
- IMU (instance 0) gyro variance above 2 Hz; VIBE X/Y/Z (instance 0);
- XKF1 (core 0) velocity step standard deviation at the log rate (m/s);
- battery: voltage drift (V/min), mean current, and the slope of the mean motor output against the
  voltage (us/V), with MOT_BAT_VOLT_MAX (0: voltage compensation off);
- log format: stream rates and jitter of RCOU/RATE/ATT, the longest gap, IMU instances, PARM count,
  message types.

Statistics are computed per segment and averaged weighted by segment length. ``REAL_LOG@END_S``
uses a log up to END_S seconds after its first RCOU record (a flight before its failure). Each
``--sim DIR`` is a folder of ``fdi-sitl generate`` logs: its healthy flights' statistics are
summarised as ranges. The table is printed; ``DIR/realism.json`` holds every figure.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import LogFormatError
from monitor.logs.dataflash import DataFlashLog

log = logging.getLogger(__name__)
Array = npt.NDArray[np.float64]

HOVER_H_MPS = 0.5
HOVER_V_MPS = 0.3
HOVER_UP_M = 1.0
HOVER_MIN_S = 12.0
HOVER_TRIM_S = 2.0


@dataclass(frozen=True)
class Segment:
    start_s: float
    end_s: float

    @property
    def length_s(self) -> float:
        return self.end_s - self.start_s


def _ekf(dfl: DataFlashLog) -> tuple[Array, dict[str, Array]]:
    """Core 0 of XKF1 (or NKF1): log time and columns."""
    for name in ("XKF1", "NKF1"):
        if name in dfl:
            c = dfl.columns(name)
            t = dfl.time_s(name)
            keep = c["C"] == 0 if "C" in c else np.ones(len(t), bool)
            return t[keep], {k: np.asarray(v[keep], float) for k, v in c.items() if k != "C"}
    raise LogFormatError(f"{dfl.name}: no XKF1 or NKF1 records")


def hover_segments(
    dfl: DataFlashLog,
    end_s: float = math.inf,
    h_mps: float = HOVER_H_MPS,
    v_mps: float = HOVER_V_MPS,
    min_s: float = HOVER_MIN_S,
) -> list[Segment]:
    """Hover segments of a log (trimmed), before ``end_s`` (log time)."""
    t, c = _ekf(dfl)
    up = np.max(c["PD"]) - c["PD"]
    hover = (np.hypot(c["VN"], c["VE"]) < h_mps) & (np.abs(c["VD"]) < v_mps)
    hover &= (up > HOVER_UP_M) & (t <= end_s)
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], hover.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if t[b - 1] - t[a] >= min_s:
            out.append(Segment(float(t[a] + HOVER_TRIM_S), float(t[b - 1] - HOVER_TRIM_S)))
    return out


PIECE_MAX_S = 20.0
GAP_S = 1.0  # a longer interval between records is a gap, not a slow stream


def _pieces(seg: Segment) -> list[Segment]:
    """A long segment cut into equal pieces of at most ``PIECE_MAX_S`` (slow manoeuvres between
    pieces are no part of a piece's noise)."""
    n = max(1, math.ceil(seg.length_s / PIECE_MAX_S))
    step = seg.length_s / n
    return [Segment(seg.start_s + k * step, seg.start_s + (k + 1) * step) for k in range(n)]


# A log with no hover (a flight that never holds still for 12 s) is measured on its steady
# airborne parts instead, and its figures are marked "relaxed".
RELAXED = {"h_mps": 2.0, "v_mps": 2.0, "min_s": 6.0}


def _detrend(x: Array) -> Array:
    """x minus its least-squares line (a slow drift is no part of the noise)."""
    i = np.arange(len(x), dtype=np.float64)
    return x - np.polyval(np.polyfit(i, x, 1), i)


def _share_above(x: Array, rate_hz: float, hz: float) -> float:
    """Share of the (detrended) variance of x at frequencies above ``hz``."""
    x = _detrend(x)
    p = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(len(x), 1.0 / rate_hz)
    total = p[1:].sum()
    return float(p[f > hz].sum() / total) if total > 0 else 0.0


def _band_rms(x: Array, rate_hz: float, lo_hz: float, hi_hz: float) -> float:
    """rms of (detrended) x in the band [lo, hi] Hz (Parseval on the periodogram)."""
    x = _detrend(x)
    n = len(x)
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    p = 2.0 * np.abs(spec) ** 2 / n**2
    band = (f >= lo_hz) & (f <= hi_hz) & (f < rate_hz / 2)
    return float(math.sqrt(p[band].sum()))


def _rate_hz(t: Array) -> float:
    return float(1.0 / np.median(np.diff(t))) if len(t) > 2 else float("nan")


def _window(
    dfl: DataFlashLog, name: str, seg: Segment, inst: str | None = None
) -> tuple[Array, dict[str, Array]]:
    if name not in dfl:
        return np.zeros(0), {}
    t = dfl.time_s(name)
    c = dfl.columns(name)
    keep = (t >= seg.start_s) & (t <= seg.end_s)
    if inst is not None and inst in c:
        keep &= c[inst] == 0
    return t[keep], {k: np.asarray(v[keep], float) for k, v in c.items() if v.dtype.kind in "fiu"}


def _motor_count(dfl: DataFlashLog) -> int:
    p = dfl.params
    n = sum(
        1
        for k, v in p.items()
        if k.startswith("SERVO") and k.endswith("_FUNCTION") and 33 <= v <= 44
    )
    return n or 4


def _rcou_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    t, c = _window(dfl, "RCOU", seg)
    m = np.stack([c[f"C{i}"] for i in range(1, _motor_count(dfl) + 1)])  # (R, n)
    hz = _rate_hz(t)
    means = m.mean(axis=1)
    return {
        "rcou_std_us": float(np.mean([_detrend(x).std() for x in m])),
        "rcou_step_us": float(np.abs(np.diff(m, axis=1)).mean()),
        "rcou_share_above_1hz": float(np.mean([_share_above(x, hz, 1.0) for x in m])),
        "spread_us": float(means.max() - means.min()),
        "rcou_mean_us": float(means.mean()),
    }


def _rate_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    t, c = _window(dfl, "RATE", seg)
    hz = _rate_hz(t)
    return {
        "rate_rp_std_dps": float(0.5 * (_detrend(c["R"]).std() + _detrend(c["P"]).std())),
        "rate_y_std_dps": float(_detrend(c["Y"]).std()),
        "rate_roll_band_dps": _band_rms(c["R"], hz, 3.5, 5.0),
    }


def _imu_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    out: dict[str, float] = {}
    t, c = _window(dfl, "IMU", seg, inst="I")
    if len(t) > 8:
        hz = _rate_hz(t)
        gyro = [c[k] for k in ("GyrX", "GyrY", "GyrZ")]
        num = sum(_share_above(x, hz, 2.0) * x.var() for x in gyro)
        den = sum(x.var() for x in gyro)
        out["imu_gyro_share_above_2hz"] = float(num / den) if den > 0 else 0.0
    t, c = _window(dfl, "VIBE", seg, inst="IMU")
    for ax in "XYZ":
        if len(t):
            out[f"vibe_{ax.lower()}_mps2"] = float(c[f"Vibe{ax}"].mean())
    return out


def _ekf_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    t, c = _ekf(dfl)
    keep = (t >= seg.start_s) & (t <= seg.end_s)
    steps = [np.diff(c[k][keep]).std() for k in ("VN", "VE", "VD")]
    return {"ekf_vel_step_std_mps": float(np.mean(steps))}


WANDER_BLOCK_S = 10.0


def _wander_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    t, c = _window(dfl, "RCOU", seg)
    blocks = int(seg.length_s // WANDER_BLOCK_S)
    if blocks < 2 or len(t) < 10:
        return {}
    m = np.stack([c[f"C{i}"] for i in range(1, _motor_count(dfl) + 1)])
    d = m - m.mean(axis=0)
    k = ((t - seg.start_s) // WANDER_BLOCK_S).astype(int)
    means = np.array([d[:, k == b].mean(axis=1) for b in range(blocks) if np.any(k == b)])
    if means.shape[0] < 2:
        return {}
    return {"rcou_wander_us": float(np.sqrt(np.mean((means - means.mean(axis=0)) ** 2)))}


def _battery_stats(dfl: DataFlashLog, seg: Segment) -> dict[str, float]:
    name = "BAT" if "BAT" in dfl else "CURR"
    cols = dfl.formats[name].columns if name in dfl else ()
    t, c = _window(dfl, name, seg, inst="Instance" if "Instance" in cols else "Inst")
    if len(t) < 10:
        return {}
    out = {
        "batt_drift_v_per_min": float(np.polyfit(t, c["Volt"], 1)[0] * 60.0),
        "batt_current_a": float(c["Curr"].mean()),
    }
    tr, cr = _window(dfl, "RCOU", seg)
    m = np.stack([cr[f"C{i}"] for i in range(1, _motor_count(dfl) + 1)]).mean(axis=0)
    v = np.interp(tr, t, c["Volt"])
    if v.std() > 0.02:
        out["rcou_per_volt_us"] = float(np.polyfit(v, m, 1)[0])
    return out


def _stream_timing(dfl: DataFlashLog, name: str) -> dict[str, float]:
    t = dfl.time_s(name)
    if name == "XKF1":
        t = t[dfl.columns(name)["C"] == 0]
    dt = np.diff(t)
    if len(dt) < 10:
        return {}
    med = float(np.median(dt))
    regular = dt[np.abs(dt - med) < 0.5 * med]
    steady = dt[dt < GAP_S]
    return {
        "rate_hz": float(1.0 / steady.mean()),  # between gaps
        "jitter_ms": float(regular.std() * 1e3),
        "longest_gap_s": float(dt.max()),
    }


def format_stats(dfl: DataFlashLog) -> dict[str, Any]:
    """Whole-log format figures: stream rates and jitter, gaps, instances, PARM and type counts."""
    out: dict[str, Any] = {"firmware": dfl.firmware}
    for name in ("RCOU", "RATE", "ATT"):
        if name in dfl:
            out[name] = _stream_timing(dfl, name)
    out["imu_instances"] = (
        int(len(np.unique(dfl.columns("IMU")["I"])))
        if "IMU" in dfl and "I" in dfl.columns("IMU")
        else 1
    )
    out["vibe_instances"] = (
        int(len(np.unique(dfl.columns("VIBE")["IMU"])))
        if "VIBE" in dfl and "IMU" in dfl.columns("VIBE")
        else 1
    )
    out["parm_count"] = len(dfl.params)
    out["message_types"] = len([n for n in dfl.counts if n != "FMT"])
    out["mot_bat_volt_max"] = float(dfl.params.get("MOT_BAT_VOLT_MAX", float("nan")))
    return out


def _first_rcou_s(dfl: DataFlashLog) -> float:
    return float(dfl.time_s("RCOU")[0]) if "RCOU" in dfl else 0.0


NOISE_STATS = (_rcou_stats, _rate_stats, _imu_stats, _ekf_stats)  # on pieces of <= 20 s
DRIFT_STATS = (_battery_stats, _wander_stats)  # on whole segments


def log_stats(path: str | Path, end_s: float | None = None) -> dict[str, Any]:
    """Every statistic of one log: hover figures (weighted over its segments) and format figures.
    ``end_s``: seconds after the first RCOU record beyond which the log is not used."""
    dfl = DataFlashLog(path)
    limit = math.inf if end_s is None else _first_rcou_s(dfl) + end_s
    segs = hover_segments(dfl, limit)
    relaxed = not segs
    if relaxed:
        segs = hover_segments(dfl, limit, **RELAXED)
    out: dict[str, Any] = {
        "log": Path(path).name,
        "relaxed": relaxed,
        "segments": [[round(s.start_s, 2), round(s.end_s, 2)] for s in segs],
        "hover_s": round(sum(s.length_s for s in segs), 2),
        "format": format_stats(dfl),
    }
    if not segs:
        log.warning("%s: no hover segment", path)
        return out
    pieces = [p for s in segs for p in _pieces(s)]
    out.update(_weighted(dfl, pieces, NOISE_STATS))
    out.update(_weighted(dfl, segs, DRIFT_STATS))
    out["motor_mean_offset_us"] = _motor_offsets(dfl, segs)
    return out


def _weighted(dfl: DataFlashLog, segs: list[Segment], fns: Sequence[Any]) -> dict[str, float]:
    """Each statistic of ``fns`` over the segments, weighted by their length."""
    per: dict[str, list[tuple[float, float]]] = {}
    for s in segs:
        for fn in fns:
            for k, v in fn(dfl, s).items():
                if math.isfinite(v):
                    per.setdefault(k, []).append((v, s.length_s))
    out = {}
    for k, vals in per.items():
        v, w = np.array(vals).T
        out[k] = float((v * w).sum() / w.sum())
    return out


def _motor_offsets(dfl: DataFlashLog, segs: list[Segment]) -> list[float]:
    """Each motor's mean output minus the mean of all motors, over the hover segments (us)."""
    parts = []
    for s in segs:
        _, c = _window(dfl, "RCOU", s)
        parts.append(np.stack([c[f"C{i}"] for i in range(1, _motor_count(dfl) + 1)]))
    m = np.concatenate(parts, axis=1).mean(axis=1)
    return [round(float(x), 2) for x in m - m.mean()]


# -- comparison and report ------------------------------------------------------------------------
ROWS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    ("RCOU std / mean step (us)", ("rcou_std_us", "rcou_step_us"), "{:.1f}"),
    ("RCOU share of variance above 1 Hz", ("rcou_share_above_1hz",), "{:.0%}"),
    ("healthy spread of motor means (us)", ("spread_us",), "{:.1f}"),
    ("RCOU wander of 10 s means (us)", ("rcou_wander_us",), "{:.1f}"),
    ("RATE roll/pitch std; yaw std (deg/s)", ("rate_rp_std_dps", "rate_y_std_dps"), "{:.2f}"),
    ("RATE roll rms 3.5-5 Hz (deg/s)", ("rate_roll_band_dps",), "{:.2f}"),
    ("IMU gyro variance above 2 Hz", ("imu_gyro_share_above_2hz",), "{:.0%}"),
    ("VIBE X / Y / Z (m/s^2)", ("vibe_x_mps2", "vibe_y_mps2", "vibe_z_mps2"), "{:.1f}"),
    ("XKF1 velocity step std (m/s)", ("ekf_vel_step_std_mps",), "{:.3f}"),
    ("battery drift (V/min); current (A)", ("batt_drift_v_per_min", "batt_current_a"), "{:.2f}"),
    ("RCOU vs voltage slope (us/V)", ("rcou_per_volt_us",), "{:.0f}"),
    ("RCOU rate (Hz); jitter (ms)", ("rcou_rate_hz", "rcou_jitter_ms"), "{:.2f}"),
    ("longest RCOU gap (s)", ("rcou_longest_gap_s",), "{:.2f}"),
    (
        "IMU instances; PARM; message types",
        ("imu_instances", "parm_count", "message_types"),
        "{:.0f}",
    ),
    ("MOT_BAT_VOLT_MAX", ("mot_bat_volt_max",), "{:.1f}"),
)


def flat(stats: dict[str, Any]) -> dict[str, float]:
    """One log's figures as one flat mapping (format figures included)."""
    f = stats.get("format", {})
    out = {
        k: float(v)
        for k, v in stats.items()
        if isinstance(v, int | float) and not isinstance(v, bool)
    }
    for k in ("imu_instances", "parm_count", "message_types", "mot_bat_volt_max"):
        if k in f:
            out[k] = float(f[k])
    for k, v in f.get("RCOU", {}).items():
        out[f"rcou_{k}"] = float(v)
    return out


def _cell(values: list[float], fmt: str) -> str:
    vals = [v for v in values if math.isfinite(v)]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    if len(vals) == 1 or fmt.format(lo) == fmt.format(hi):
        return fmt.format(lo)
    return f"{fmt.format(lo)}-{fmt.format(hi)} (median {fmt.format(float(np.median(vals)))})"


def column(logs: list[dict[str, float]]) -> list[str]:
    """The table's cells for a group of logs: each figure's range over them."""
    cells = []
    for _, keys, fmt in ROWS:
        parts = [_cell([x.get(k, math.nan) for x in logs], fmt) for k in keys]
        cells.append(" / ".join(parts))
    return cells


def table(groups: dict[str, list[dict[str, float]]]) -> str:
    """A Markdown table: one row per statistic, one column per group of logs."""
    cols = {name: column(logs) for name, logs in groups.items()}
    head = "| property | " + " | ".join(f"{n} ({len(groups[n])})" for n in cols) + " |"
    lines = [head, "|---" * (len(cols) + 1) + "|"]
    for r, (label, _, _) in enumerate(ROWS):
        lines.append(f"| {label} | " + " | ".join(c[r] for c in cols.values()) + " |")
    return "\n".join(lines)


def cut_effect(healthy: dict[str, Any], cut: dict[str, Any]) -> dict[str, float]:
    """A cut propeller against a healthy flight of the same vehicle: the ratios of RATE std and of
    VIBE (mean of the axes), and the largest motor-mean offset of the cut flight minus the
    healthy one's for that motor (us)."""
    vibe = [f"vibe_{a}_mps2" for a in "xyz"]
    off_h, off_c = np.array(healthy["motor_mean_offset_us"]), np.array(cut["motor_mean_offset_us"])
    j = int(np.argmax(off_c - off_h))
    return {
        "rate_std_ratio": float(cut["rate_rp_std_dps"] / healthy["rate_rp_std_dps"]),
        "vibe_ratio": float(np.mean([cut[k] for k in vibe]) / np.mean([healthy[k] for k in vibe])),
        "cut_motor": j + 1,
        "cut_motor_offset_us": float(off_c[j] - off_h[j]),
    }


def sim_logs(folder: Path, healthy_only: bool = True) -> list[Path]:
    """The logs of an ``fdi-sitl generate`` folder (healthy flights only by default)."""
    out = []
    for p in sorted(folder.glob("*.bin")):
        lab = p.with_suffix(".json")
        faults = json.loads(lab.read_text()).get("faults", []) if lab.exists() else []
        if not (healthy_only and faults):
            out.append(p)
    return out


def _quiet(log: Path) -> bool:
    """Whether a simulated log's vehicle is a quiet one (its label's realism draws)."""
    lab = log.with_suffix(".json")
    realism = json.loads(lab.read_text()).get("realism", {}) if lab.exists() else {}
    return bool(realism.get("quiet", False))


def _real_arg(text: str) -> tuple[Path, float | None]:
    head, sep, tail = text.rpartition("@")
    if sep and head:
        try:
            return Path(head), float(tail)
        except ValueError:
            pass
    return Path(text), None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fdi-sitl realism", description=__doc__.split("\n\n")[0])
    p.add_argument("real", nargs="*", help="real logs, LOG or LOG@END_S")
    p.add_argument("--sim", type=Path, action="append", default=[], help="a generate folder")
    p.add_argument(
        "--cut",
        action="append",
        default=[],
        metavar="HEALTHY_LOG,CUT_LOG",
        help="a healthy and a cut-propeller log of one vehicle (real or simulated)",
    )
    p.add_argument("--out", type=Path, required=True, help="folder for realism.json")
    return p


def run(argv: Sequence[str]) -> dict[str, Any]:
    ns = build_parser().parse_args(list(argv))
    report: dict[str, Any] = {"real": [], "sim": {}, "cut": [], "targets": {}}
    groups: dict[str, list[dict[str, float]]] = {}
    for text in ns.real:
        path, end = _real_arg(text)
        st = log_stats(path, end)
        report["real"].append(st)
        groups[path.stem] = [flat(st)]
    for folder in ns.sim:
        stats = [{**log_stats(p), "quiet": _quiet(p)} for p in sim_logs(folder)]
        report["sim"][str(folder)] = stats
        report["targets"][str(folder)] = targets(stats)
        groups[f"sim {folder.name}"] = [flat(s) for s in stats]
    for pair in ns.cut:
        a, _, b = pair.partition(",")
        report["cut"].append({"healthy": a, "cut": b, **cut_effect(log_stats(a), log_stats(b))})
    report["table"] = table(groups)
    ns.out.mkdir(parents=True, exist_ok=True)
    (ns.out / "realism.json").write_text(json.dumps(report, indent=1, sort_keys=True))
    return report


def main(argv: Sequence[str]) -> int:
    report = run(argv)
    print(report["table"])
    for folder, met in report["targets"].items():
        missed = [k for k, v in met.items() if not v]
        print(
            f"targets {folder}: {len(met) - len(missed)} of {len(met)} met; missed: {missed or 'none'}"
        )
    for c in report["cut"]:
        print(
            f"cut {Path(c['cut']).name} against {Path(c['healthy']).name}: RATE std x"
            f"{c['rate_std_ratio']:.2f}, VIBE x{c['vibe_ratio']:.2f}, motor {c['cut_motor']} "
            f"{c['cut_motor_offset_us']:+.0f} us"
        )
    return 0


# -- the targets for simulated healthy hovers -------------------------------------------
REAL_VIBE_MPS2 = {"x": (2.8, 3.1), "y": (5.2, 5.5), "z": (9.6, 10.7)}  # rrc good-prop hovers
REAL_CURRENT_A = 14.4  # the rrc quad's hover current: battery drift is compared at it
REAL_WANDER_US = (7.9, 12.3)  # the real quads' RCOU wander of 10 s means (rrc, discuss)


def _all_in(values: list[float], lo: float, hi: float) -> bool:
    return bool(values) and all(lo <= v <= hi for v in values)


QUIET_STEP_US = 10.0  # the drawn RCOU step must reach below this (andy 10, discuss 0036 7.7)
LOUD_STEP_US = 40.0  # and above this (rrc 42)


def targets(flights: list[dict[str, Any]]) -> dict[str, bool]:
    """Each target of the realism issue (section 3) over the statistics of a group of simulated
    healthy hovers (``log_stats`` of each, with ``quiet`` from its label): True where met.

    The per-flight noise targets are those of the loud real vehicles (rrc, discuss 0039); the
    quiet ones (andy: RCOU std 9.1 us, RATE 2.0 deg/s; discuss 0036: 32 % of its RCOU variance
    above 1 Hz) miss them, and so do the simulator's quiet vehicles, drawn to cover the real
    range of the RCOU step: those targets are checked on the flights of the other vehicles, the
    medians and the step's range on every flight."""
    f = [flat(s) for s in flights]
    loud = [x for x, s in zip(f, flights, strict=True) if not s.get("quiet")]

    def col(k: str, rows: list[dict[str, float]] | None = None) -> list[float]:
        return [x[k] for x in (f if rows is None else rows) if k in x and math.isfinite(x[k])]

    spread = col("spread_us")
    out = {
        "rcou_step_median_25us": bool(col("rcou_step_us")) and np.median(col("rcou_step_us")) >= 25,
        "rcou_step_range_covers_real": bool(col("rcou_step_us"))
        and min(col("rcou_step_us")) <= QUIET_STEP_US
        and max(col("rcou_step_us")) >= LOUD_STEP_US,
        "rcou_std_12_47us": _all_in(col("rcou_std_us", loud), 12, 47),
        "rcou_share_above_1hz_55pct": _all_in(col("rcou_share_above_1hz", loud), 0.55, 1.0),
        "rate_rp_std_4_9dps": _all_in(col("rate_rp_std_dps", loud), 4, 9),
        "rate_band_2dps": _all_in(col("rate_roll_band_dps", loud), 2, math.inf),
        "imu_share_above_2hz_70pct": _all_in(col("imu_gyro_share_above_2hz", loud), 0.70, 1.0),
        "rcou_share_above_1hz_median_55pct": bool(col("rcou_share_above_1hz"))
        and np.median(col("rcou_share_above_1hz")) >= 0.55,
        "rate_rp_std_median_4_9dps": bool(col("rate_rp_std_dps"))
        and 4 <= np.median(col("rate_rp_std_dps")) <= 9,
        "rcou_wander_median_within_2x": bool(col("rcou_wander_us"))
        and REAL_WANDER_US[0] / 2 <= np.median(col("rcou_wander_us")) <= REAL_WANDER_US[1] * 2,
        "spread_median_30us": bool(spread) and np.median(spread) >= 30,
        "spread_p90_60us": bool(spread) and np.percentile(spread, 90) >= 60,
        "xkf1_step_0.009_0.035": _all_in(col("ekf_vel_step_std_mps"), 0.009, 0.035),
        "stream_rate_9.5_10hz": _all_in(col("rcou_rate_hz"), 9.5, 10.0),
        "jitter_1_2ms": _all_in(col("rcou_jitter_ms"), 1.0, 2.0),
    }
    for ax, (lo, hi) in REAL_VIBE_MPS2.items():
        v = col(f"vibe_{ax}_mps2")
        out[f"vibe_{ax}_within_2x"] = bool(v) and lo / 2 <= float(np.median(v)) <= hi * 2
    off = [x for x in f if x.get("mot_bat_volt_max", 1.0) == 0.0 and "batt_current_a" in x]
    drift = [x["batt_drift_v_per_min"] * REAL_CURRENT_A / x["batt_current_a"] for x in off]
    # the drift depends on the drawn initial charge (the slope of the discharge curve there):
    # the targets hold for the median of the vehicles without compensation
    slope = [x["rcou_per_volt_us"] for x in off if "rcou_per_volt_us" in x]
    out["drift_compensation_off_median"] = bool(drift) and -0.35 <= np.median(drift) <= -0.25
    out["slope_compensation_off_median"] = bool(slope) and -170 <= np.median(slope) <= -65
    return {k: bool(v) for k, v in out.items()}
