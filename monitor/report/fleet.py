"""``fdi-monitor fleet LOGDIR_OR_GLOB --out DIR [--address ray://...]``: many logs on Ray.

Each log is one Ray task (``fleet_row``): the report's replay (``monitor.report.record``, the
daemon's own replay path), its page, and one row of the fleet table. ``DIR/fleet.parquet`` and
``DIR/fleet.csv`` hold the rows (log, vehicle, frame, the verdict per rotor, the first alert, the
UNKNOWN share and its reasons, the error of a log that failed); ``DIR/index.html`` links each
log's page. A log that fails is a row with its error, never the end of the run.
"""

from __future__ import annotations

import argparse
import glob
import html
import logging
import math
import re
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from monitor.errors import ConfigError, FdiError

log = logging.getLogger(__name__)

SUFFIXES = (".bin", ".tlog")
TABLE_STEM = "fleet"


@dataclass(frozen=True)
class FleetJob:
    log: str
    out_dir: str
    stem: str
    config: str | None = None
    model: str | None = None
    calibration: str | None = None
    in_flight_baseline: bool | None = None
    png: bool = False
    pages: bool = True


def find_logs(patterns: Sequence[str]) -> list[Path]:
    """Logs under each folder (recursively) or matching each glob, sorted, each once."""
    found: set[Path] = set()
    for pat in patterns:
        p = Path(pat)
        if p.is_dir():
            found |= {q for q in p.rglob("*") if q.suffix.lower() in SUFFIXES and q.is_file()}
        elif p.is_file():
            found.add(p)
        else:
            found |= {
                Path(q)
                for q in glob.glob(pat, recursive=True)
                if Path(q).suffix.lower() in SUFFIXES and Path(q).is_file()
            }
    return sorted(found)


def _rotor_columns(rec: Any) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for v in rec.final():
        k = v.rotor
        row[f"rotor{k}_state"] = v.state
        row[f"rotor{k}_severity"] = v.severity
        row[f"rotor{k}_lo"] = v.lo
        row[f"rotor{k}_hi"] = v.hi
    return row


def row_of(rec: Any, page: str) -> dict[str, Any]:
    """The fleet table's row for one replayed log (a ``FlightRecord``)."""
    from monitor.report.page import truth_words, verdict_words

    words, named = verdict_words(rec)
    first = rec.first_alert
    row: dict[str, Any] = {
        "log": rec.log,
        "page": page,
        "vehicle": rec.vehicle,
        "frame": rec.frame.name if rec.frame is not None else "",
        "rotor_channel": rec.channel,
        "model": rec.model.get("model", ""),
        "verdict": words,
        "damaged_rotors": ",".join(map(str, named)),
        "first_alert_s": first.t_s if first is not None else math.nan,
        "first_alert_rotor": first.rotor if first is not None else 0,
        "first_alert_level": first.new.name if first is not None else "",
        "alerts": len(rec.alerts),
        "duration_s": float(rec.t_s[-1] - rec.t_s[0]) if len(rec.t_s) > 1 else 0.0,
        "unknown_share": rec.unknown_share,
        "unknown_reasons": "; ".join(f"{why} ({n})" for why, n in rec.unknown_reasons),
        "truth": truth_words(rec.truth) if rec.truth is not None else "",
        "truth_rotors": ",".join(str(f.rotor) for f in rec.truth or []),
        "replay_wall_s": rec.wall_s,
        "error": "",
    }
    row.update(_rotor_columns(rec))
    return row


def error_row(log_path: str, error: str) -> dict[str, Any]:
    return {"log": log_path, "page": "", "verdict": "", "error": error or "failed"}


def fleet_row(job: FleetJob) -> dict[str, Any]:
    """One log: replay, page (and PNG), row. Runs in a Ray worker (or in-process, serially)."""
    from monitor.report.record import monitor_config, replay_log

    t0 = time.perf_counter()
    try:
        cfg = monitor_config(
            job.log,
            config=job.config,
            model=job.model,
            calibration=job.calibration,
            in_flight_baseline=job.in_flight_baseline,
        )
        rec = replay_log(job.log, cfg)
        page = ""
        if job.pages:
            from monitor.report.page import write_page

            page = write_page(rec, Path(job.out_dir), job.stem).name
        if job.png:
            from monitor.report.png import write_png

            write_png(rec, Path(job.out_dir) / f"{job.stem}.png")
    except (FdiError, OSError) as exc:
        row = error_row(job.log, f"{type(exc).__name__}: {exc}")
    else:
        row = row_of(rec, page)
    row["task_wall_s"] = time.perf_counter() - t0
    return row


def run_rows(
    jobs: Sequence[FleetJob], address: str | None, num_cpus: int, serial: bool
) -> Iterator[dict[str, Any]]:
    """The rows in job order: on Ray, or one after the other in this process (``serial``)."""
    if serial:
        for job in jobs:
            yield fleet_row(job)
        return
    from monitor.report.onray import ray_map

    for job, out in zip(
        jobs, ray_map(fleet_row, jobs, address=address, num_cpus=num_cpus), strict=True
    ):
        yield out.value if out.ok and out.value is not None else error_row(job.log, out.error)


_PER_ROTOR = re.compile(r"^rotor(\d+)_(state|severity|lo|hi)$")
_ROTOR_FIELDS = ("state", "severity", "lo", "hi")


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The rows' columns: the log's own first, then rotor 1's state, severity, lo, hi, ..."""
    cols: list[str] = []
    per_rotor: set[tuple[int, int, str]] = set()
    for row in rows:
        for c in row:
            m = _PER_ROTOR.match(c)
            if m:
                per_rotor.add((int(m.group(1)), _ROTOR_FIELDS.index(m.group(2)), c))
            elif c not in cols:
                cols.append(c)
    return cols + [c for _, _, c in sorted(per_rotor)]


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """``fleet.parquet`` and ``fleet.csv`` (pandas, pyarrow)."""
    from monitor.report import require

    pd = require("pandas", "the fleet table")
    require("pyarrow", "the fleet table's Parquet file")
    df = pd.DataFrame(list(rows), columns=_columns(rows))
    pq, csv = out / f"{TABLE_STEM}.parquet", out / f"{TABLE_STEM}.csv"
    df.to_parquet(pq, index=False)
    df.to_csv(csv, index=False)
    return pq, csv


def write_index(rows: Sequence[dict[str, Any]], out: Path, wall_s: float) -> Path:
    items = []
    for r in rows:
        name = html.escape(Path(str(r["log"])).name)
        link = f"<a href='{html.escape(str(r['page']))}'>{name}</a>" if r.get("page") else name
        err = html.escape(str(r.get("error", "")))
        cls = " class='error'" if err else ""
        share = r.get("unknown_share", math.nan)
        share_txt = f"{100 * share:.0f} %" if isinstance(share, float) and share == share else ""
        items.append(
            f"<tr{cls}><td>{link}</td><td>{html.escape(str(r.get('vehicle', '')))}</td>"
            f"<td>{html.escape(str(r.get('frame', '')))}</td>"
            f"<td>{html.escape(str(r.get('verdict', '')))}{err}</td>"
            f"<td>{html.escape(str(r.get('truth', '')))}</td><td>{share_txt}</td></tr>"
        )
    failed = sum(1 for r in rows if r.get("error"))
    page = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>fdi-monitor fleet"
        "</title><style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse}"
        "td,th{border-bottom:1px solid #ddd;padding:3px 8px;text-align:left}"
        ".error td{background:#fee}</style></head><body>"
        f"<h1>Fleet: {len(rows)} logs, {failed} failed, in {wall_s:.1f} s</h1>"
        f"<p>Table: <a href='{TABLE_STEM}.csv'>{TABLE_STEM}.csv</a>, "
        f"<a href='{TABLE_STEM}.parquet'>{TABLE_STEM}.parquet</a></p>"
        "<table id='fleet'><tr><th>log</th><th>vehicle</th><th>frame</th><th>verdict</th>"
        "<th>truth</th><th>UNKNOWN</th></tr>" + "".join(items) + "</table></body></html>"
    )
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path


def build_parser() -> argparse.ArgumentParser:
    from monitor.daemon.live import add_replay_options

    p = argparse.ArgumentParser(
        prog="fdi-monitor fleet",
        description="Replay many logs in parallel on Ray; one table and an index of reports.",
    )
    p.add_argument("sources", nargs="+", metavar="LOGDIR_OR_GLOB")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--address",
        metavar="ray://HOST:PORT",
        help="an existing Ray cluster (default: a local Ray of --num-cpus workers)",
    )
    p.add_argument("--num-cpus", type=int, default=2, help="local Ray workers (default 2)")
    p.add_argument("--serial", action="store_true", help="no Ray: one log after the other")
    p.add_argument("--png", action="store_true", help="a PNG summary per log too")
    p.add_argument("--no-pages", action="store_true", help="the table only")
    add_replay_options(p)
    return p


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    from monitor.report import FLEET_EXTRA, MissingExtraError, require
    from monitor.report.page import page_names

    require("pandas", "fdi-monitor fleet")
    if not args.serial:
        from monitor.report.onray import available

        if not available():
            raise MissingExtraError(
                f"fdi-monitor fleet needs ray, which is not installed: {FLEET_EXTRA}"
            )
    logs = find_logs(args.sources)
    if not logs:
        raise ConfigError(f"no .bin / .tlog logs in {' '.join(args.sources)}")
    if args.num_cpus < 1:
        raise ConfigError("--num-cpus: must be >= 1")
    out = Path(args.out).resolve()  # Ray workers may run in another folder (or on other nodes)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        FleetJob(
            str(p.resolve()),
            str(out),
            stem,
            args.config,
            args.model,
            args.calibration,
            args.in_flight_baseline,
            args.png,
            not args.no_pages,
        )
        for p, stem in zip(logs, page_names(logs), strict=True)
    ]
    t0 = time.perf_counter()
    rows = []
    for row in run_rows(jobs, args.address, args.num_cpus, args.serial):
        rows.append(row)
        print(f"{row['log']}: {row.get('error') or row.get('verdict')}", flush=True)
    wall = time.perf_counter() - t0
    pq, csv = write_table(rows, out)
    index = write_index(rows, out, wall)
    failed = sum(1 for r in rows if r.get("error"))
    print(f"{len(rows)} logs ({failed} failed) in {wall:.1f} s: {index}, {pq}, {csv}")
    return 0
