"""Log reading speed: our reader against a plain pymavlink ``recv_match`` loop, in one run.

For each real log (../shared/data/real_logs, or --logs DIR): the time to turn the file into
canonical data (``monitor.logs.readers.load_log``), and into windows (``monitor.pipeline.window.log_windows``:
read, timeline, windows), against a pymavlink loop that extracts the same messages and fields
(ATT, RATE, XKF1/XKF4 or NKF1, ESC, RCOU, PARM, EV, ARM, MSG) into Python lists.

The three are timed in interleaved rounds (pymavlink, ours, ours with windows, then again), best of
--repeat rounds for each, so that load from other processes on a shared machine hits all three
alike. Wall-clock seconds give the ratios; the CPU seconds of this process are recorded beside
them (``*_cpu_s``, ``ratio_*_cpu``), which other processes disturb less.

    .venv/bin/python benchmarks/bench_logread.py [--logs DIR] [--out FILE.json] [--repeat N]

Prints a table and writes JSON (default benchmarks/results/bench_logread.json) with per-log times
and ratios (pymavlink time / ours). Target: at least 10x.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_LOGS = ROOT.parent / "shared" / "data" / "real_logs"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "bench_logread.json"

# The raw fields the decode table reads, per message type: what the pymavlink loop extracts.
FIELDS: dict[str, tuple[str, ...]] = {
    "ATT": ("TimeUS", "Roll", "Pitch", "Yaw"),
    "RATE": ("TimeUS", "R", "P", "Y"),
    "XKF1": ("TimeUS", "C", "PN", "PE", "PD", "VN", "VE", "VD"),
    "XKF4": ("TimeUS", "C", "PI"),
    "NKF1": ("TimeUS", "PN", "PE", "PD", "VN", "VE", "VD"),
    "ESC": ("TimeUS", "Instance", "RPM"),
    "RCOU": ("TimeUS", *[f"C{k}" for k in range(1, 15)]),
    "PARM": ("Name", "Value"),
    "EV": ("TimeUS", "Id"),
    "ARM": ("TimeUS", "ArmState"),
    "MSG": ("TimeUS", "Message"),
}


def pymavlink_loop(path: Path) -> dict[str, dict[str, list[Any]]]:
    """A plain pymavlink loop: recv_match on the wanted types, fields appended to lists."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    out: dict[str, dict[str, list[Any]]] = {}
    types = list(FIELDS)
    while (msg := conn.recv_match(type=types)) is not None:
        kind = msg.get_type()
        cols = out.setdefault(kind, {f: [] for f in FIELDS[kind]})
        for f in FIELDS[kind]:
            cols[f].append(getattr(msg, f, None))
    conn.close()
    return out


def _timed(fn: Callable[[], Any]) -> tuple[float, float, Any]:
    """(wall s, CPU s of this process, result) of one call."""
    w, c = time.perf_counter(), time.process_time()
    result = fn()
    return time.perf_counter() - w, time.process_time() - c, result


def _rounds(fns: dict[str, Callable[[], Any]], repeat: int) -> dict[str, tuple[float, float, Any]]:
    """Best wall and CPU time of each function over ``repeat`` interleaved rounds."""
    best: dict[str, tuple[float, float, Any]] = {}
    for _ in range(repeat):
        for name, fn in fns.items():
            w, c, result = _timed(fn)
            if name in best:
                w, c = min(w, best[name][0]), min(c, best[name][1])
            best[name] = (w, c, result)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=Path, default=DEFAULT_LOGS)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    paths = sorted(args.logs.glob("*.bin"))
    if not paths:
        print(f"no .bin logs in {args.logs}")
        return 2
    has_window = importlib.util.find_spec("monitor.pipeline.window") is not None
    print(
        f"{'log':44s} {'MB':>5s} {'pymavlink s':>11s} {'ours s':>8s} {'ratio':>6s} "
        f"{'+windows s':>10s} {'ratio':>6s}"
    )
    rows = [measure_log(p, args.repeat, has_window) for p in paths]
    summary = summarise(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    env = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "repeat": args.repeat,
        "timing": "best of interleaved rounds",
    }
    args.out.write_text(json.dumps({"summary": summary, "logs": rows, "env": env}, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


def measure_log(p: Path, repeat: int, has_window: bool) -> dict[str, Any]:
    """pymavlink's read loop against ours (decode, and decode plus windows) on one log: best of
    ``repeat`` interleaved rounds; printed as a row."""
    from monitor.errors import FdiError
    from monitor.logs.readers import load_log

    fns: dict[str, Callable[[], Any]] = {
        "pymavlink": lambda p=p: pymavlink_loop(p),
        "decode": lambda p=p: load_log(p),
    }
    win_error = ""
    if has_window:
        from monitor.pipeline.window import log_windows

        try:
            log_windows(p)
            fns["windows"] = lambda p=p: log_windows(p)
        except FdiError as exc:
            win_error = str(exc)
    best = _rounds(fns, repeat)
    t_pm, c_pm, _ = best["pymavlink"]
    t_ours, c_ours, data = best["decode"]
    row: dict[str, Any] = {
        "log": p.name,
        "size_mb": round(p.stat().st_size / 1e6, 3),
        "pymavlink_s": t_pm,
        "ours_decode_s": t_ours,
        "ratio_decode": t_pm / t_ours,
        "pymavlink_cpu_s": c_pm,
        "ours_decode_cpu_s": c_ours,
        "ratio_decode_cpu": c_pm / c_ours,
        "samples": sum(len(s) for s in data.streams.values()),
    }
    if "windows" in best:
        t_win, c_win, (_, win) = best["windows"]
        row.update(
            ours_windows_s=t_win,
            ratio_windows=t_pm / t_win,
            ours_windows_cpu_s=c_win,
            ratio_windows_cpu=c_pm / c_win,
            windows=len(win.x),
        )
    elif has_window:
        row.update(ours_windows_s=None, ratio_windows=None, windows_error=win_error)
    tw = row.get("ours_windows_s")
    win_cols = f"{tw:10.4f} {t_pm / tw:6.1f}" if tw else f"{'n/a':>10s} {'':>6s}"
    print(
        f"{p.name:44s} {row['size_mb']:5.2f} {t_pm:11.3f} {t_ours:8.4f} "
        f"{t_pm / t_ours:6.1f} {win_cols}",
        flush=True,
    )
    return row


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The ratios over every log (printed), against the target of 10x."""
    ratios = [r["ratio_decode"] for r in rows]
    win_ratios = [r["ratio_windows"] for r in rows if r.get("ratio_windows")]
    total_pm = sum(r["pymavlink_s"] for r in rows)
    total_ours = sum(r["ours_decode_s"] for r in rows)
    summary = {
        "logs": len(rows),
        "total_pymavlink_s": total_pm,
        "total_ours_decode_s": total_ours,
        "ratio_decode_total": total_pm / total_ours,
        "ratio_decode_min": min(ratios),
        "ratio_decode_median": statistics.median(ratios),
        "ratio_windows_min": min(win_ratios) if win_ratios else None,
        "ratio_windows_median": statistics.median(win_ratios) if win_ratios else None,
        "ratio_decode_cpu_min": min(r["ratio_decode_cpu"] for r in rows),
        "ratio_windows_cpu_min": min(
            (r["ratio_windows_cpu"] for r in rows if r.get("ratio_windows_cpu")), default=None
        ),
        "logs_below_target_windows": [
            r["log"] for r in rows if r.get("ratio_windows") and r["ratio_windows"] < 10.0
        ],
        "target_ratio": 10.0,
    }
    print(
        f"total: pymavlink {total_pm:.2f} s, ours {total_ours:.3f} s, "
        f"ratio {summary['ratio_decode_total']:.1f}x (min {min(ratios):.1f}x)"
        + (f"; with windows min {min(win_ratios):.1f}x" if win_ratios else "")
    )
    if summary["ratio_windows_cpu_min"] is not None:
        print(
            f"CPU time ratios: decode min {summary['ratio_decode_cpu_min']:.1f}x, "
            f"with windows min {summary['ratio_windows_cpu_min']:.1f}x"
        )
    return summary


if __name__ == "__main__":
    raise SystemExit(main())
