"""``fdi-monitor report LOG [LOG ...] --out DIR``: one HTML page and one PNG per log."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from monitor.daemon.live import add_replay_options
from monitor.errors import ConfigError, FdiError

if TYPE_CHECKING:
    from monitor.report.record import FlightRecord

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fdi-monitor report",
        description="Post-flight report: replays each log as fdi-monitor --connect LOG does and "
        "writes a self-contained HTML page (Plotly, works offline) and a PNG summary.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG", help=".bin / .tlog logs")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the pages")
    p.add_argument("--no-png", action="store_true", help="HTML pages only")
    add_replay_options(p)
    return p


def report_one(
    log_path: Path, out_dir: Path, stem: str, args: argparse.Namespace, png: bool = True
) -> tuple[Path, FlightRecord]:
    """Replay one log and write its page (and PNG); returns the page and the FlightRecord."""
    from monitor.report.page import write_page
    from monitor.report.record import monitor_config, replay_log

    cfg = monitor_config(
        log_path,
        config=args.config,
        model=args.model,
        calibration=args.calibration,
        in_flight_baseline=args.in_flight_baseline,
    )
    rec = replay_log(log_path, cfg)
    page = write_page(rec, out_dir, stem)
    if png:
        from monitor.report.png import write_png

        write_png(rec, out_dir / f"{stem}.png")
    return page, rec


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    from monitor.report import require
    from monitor.report.page import page_names, verdict_words

    require("plotly", "fdi-monitor report")  # fail before the first replay, not after it
    logs = [Path(s) for s in args.logs]
    missing = [str(p) for p in logs if not p.is_file()]
    if missing:
        raise ConfigError(f"no such log file: {', '.join(missing)}")
    out = Path(args.out)
    failed = 0
    for path, stem in zip(logs, page_names(logs), strict=True):
        try:
            page, rec = report_one(path, out, stem, args, png=not args.no_png)
        except (FdiError, OSError) as exc:  # this log has no page; the others go on
            failed += 1
            log.error("%s: no report: %s", path, exc)
            continue
        print(f"{page}: {verdict_words(rec)[0]}")
    return 1 if failed else 0
