"""Helpers for the evaluation protocols (``training/protocols.sh``, ``docs/evaluation.md``).

``python -m training.protocols merge OUT PART...`` joins generated data sets (each a folder from
``fdi-sitl generate``) into one folder of hard links, flights renamed ``<part>-<flight>``, with a
``manifest.json`` that names every part's manifest hash (so the merged set has its own identity).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from monitor.errors import FdiError
from training.dataset import LOG_SUFFIXES, list_flights


def _link(src: Path, dst: Path) -> None:
    if dst.exists():
        dst.unlink()
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def merge(out: str | Path, parts: Sequence[str | Path]) -> Path:
    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    entries = []
    flights = []
    for part in map(Path, parts):
        man = part / "manifest.json"
        digest = hashlib.sha256(man.read_bytes()).hexdigest() if man.is_file() else ""
        entries.append({"part": part.name, "path": str(part), "manifest_sha256": digest})
        for lab in list_flights(part):
            name = f"{part.name}-{lab.name}"
            label = dict(lab.raw)
            label["log"] = name + lab.log_path.suffix
            (o / f"{name}.json").write_text(json.dumps(label, indent=1))
            _link(lab.log_path, o / label["log"])
            flights.append({"name": name, "part": part.name, "airframe": lab.airframe,
                            "wind": lab.wind, "healthy": lab.healthy})  # fmt: skip
    if not flights:
        raise FdiError("no flights to merge")
    manifest = {"generator": "training.protocols merge", "parts": entries, "flights": flights}
    (o / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return o


def calibrate_airframes(data: str | Path, out: str | Path, per_airframe: int = 1) -> list[Path]:
    """``fdi-monitor calibrate`` on the first ``per_airframe`` healthy flights of every airframe in
    ``data``; writes ``OUT/<airframe id>.yaml`` (what ``fdi-train evaluate --calibration OUT``
    reads)."""
    from monitor.calibrate import calibrate_logs

    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    by_af: dict[str, list[Path]] = {}
    for lab in list_flights(data):
        if lab.healthy:
            by_af.setdefault(lab.airframe, []).append(lab.log_path)
    written = []
    for af, logs in sorted(by_af.items()):
        cal = calibrate_logs(logs[:per_airframe])
        cal.save(o / f"{af}.yaml")
        written.append(o / f"{af}.yaml")
    if not written:
        raise FdiError(f"no healthy flight in {data} to calibrate on")
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.protocols")
    sub = parser.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("merge", help="join generated data sets into one folder")
    m.add_argument("out")
    m.add_argument("parts", nargs="+")
    c = sub.add_parser("calibrate-airframes", help="one calibration file per airframe")
    c.add_argument("data")
    c.add_argument("out")
    c.add_argument("--per-airframe", type=int, default=1, help="healthy flights per airframe")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if args.cmd == "merge":
            out = merge(args.out, args.parts)
            n = sum(1 for p in out.iterdir() if p.suffix in LOG_SUFFIXES)
            print(f"{out}: {n} flights")
        else:
            files = calibrate_airframes(args.data, args.out, args.per_airframe)
            print(f"{args.out}: {len(files)} airframe calibrations")
    except FdiError as exc:
        print(f"protocols: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
