"""Helpers for the evaluation protocols (``training/protocols.sh``, ``docs/evaluation.md``).

``python -m training.protocols merge OUT PART...`` joins generated data sets (each a folder from
``fdi-sitl generate``) into one folder of hard links, flights renamed ``<part>-<flight>``, with a
``manifest.json`` that names every part's manifest hash (so the merged set has its own identity).

``python -m training.protocols record-flights MODEL.onnx DATA [--write]`` records in a model's
metadata the flights it was trained and validated on (names and log SHA-256,
``ModelMeta.train_flights``, ``val_flights``) from its training data regenerated from the seeds:
the split is drawn again from the flight names with the model's recorded split (seed, fractions,
training-only prefixes) and refused unless it gives the model's recorded test flights. The logs'
SHA-256 are recorded only when ``DATA``'s manifest hash is the model's (the logs are byte for byte
those it trained on); else the names alone, and ``training.flights_record`` says so. The
network is not touched.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from monitor.errors import FdiError
from training.dataset import LOG_SUFFIXES, list_flights, manifest_hash
from training.evalreport import fmt_value
from training.splits import split_flights


def record_flights(model_path: str | Path, data: str | Path, write: bool = False) -> dict[str, Any]:
    """The training and validation flights of the model at ``model_path`` in ``data`` (its
    training data, regenerated), checked against its recorded test flights; written into its
    metadata (embedded and sidecar) with ``write``. Returns a summary."""
    import onnx

    from monitor.model.infer import Model
    from training.heldout import log_sha256
    from training.onnx_meta import save_onnx

    meta = Model.load(model_path).meta
    sp = dict(meta.training["split"])
    if sp.get("kind", "flight") != "flight":
        raise FdiError(f"{model_path}: a {sp.get('kind')} split holds no held-out flights")
    labels = {lab.name: lab for lab in list_flights(data)}
    names = sorted(labels)
    tr, va, te = split_flights(
        names,
        names,
        float(sp["val_frac"]),
        float(sp["test_frac"]),
        int(sp["seed"]),
        sp.get("train_only") or (),
    )
    if sorted(te) != sorted(sp["test_flights"]):
        raise FdiError(f"{data}: the split drawn again does not give {model_path}'s test flights")
    same = manifest_hash(data) == meta.data_manifest_hash
    # the logs' hashes only where the regenerated data is the data trained on, byte for byte
    # (its manifest, which holds every log's SHA-256, is the model's); else the names alone
    digest = (lambda n: log_sha256(labels[n].log_path)) if same else (lambda n: "")
    train = {n: digest(n) for n in sorted(tr)}
    val = {n: digest(n) for n in sorted(va)}
    record = {
        "from": f"{Path(data).name} regenerated from its seeds (training/protocols.sh)",
        "manifest": manifest_hash(data),
        "hashes": same,
    }
    if write:
        training = dict(meta.training) | {"flights_record": record}
        new = replace(meta, train_flights=train, val_flights=val, training=training)
        save_onnx(onnx.load(str(model_path)), new, model_path)
    return {
        "model": str(model_path),
        "train": len(train),
        "val": len(val),
        "test": len(te),
        "manifest_matches": same,
    }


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
            flights.append(
                {
                    "name": name,
                    "part": part.name,
                    "airframe": lab.airframe,
                    "wind": lab.wind,
                    "healthy": lab.healthy,
                }
            )
    if not flights:
        raise FdiError("no flights to merge")
    manifest = {"generator": "training.protocols merge", "parts": entries, "flights": flights}
    (o / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return o


def val_flights(
    data: str | Path,
    out: str | Path,
    seed: int = 0,
    val_frac: float = 0.15,
    test_frac: float = 0.2,
    train_only: Sequence[str] = ("wide-",),
) -> list[str]:
    """Link the validation flights of a flight split of ``data`` (the split of a training config
    with these keys; the defaults are the shipped models') into ``out``: a folder that
    ``fdi-train evaluate`` scores whole, where variants are compared (the test flights untouched)."""
    from training.splits import split_flights

    labels = list_flights(data)
    names = [lab.name for lab in labels]
    _, val, _ = split_flights(names, names, val_frac, test_frac, seed, train_only)
    if not val:
        raise FdiError(f"no validation flight in {data}")
    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    for lab in labels:
        if lab.name in val:
            (o / f"{lab.name}.json").write_text(json.dumps(lab.raw, indent=1))
            _link(lab.log_path, o / lab.log_path.name)
    return sorted(val)


def calibrate_airframes(
    data: str | Path, out: str | Path, per_airframe: int = 1, rotor_channel: str = "auto"
) -> list[Path]:
    """``fdi-monitor calibrate`` on the first ``per_airframe`` healthy flights of every airframe in
    ``data``; writes ``OUT/<airframe id>.yaml`` (what ``fdi-train evaluate --calibration OUT``
    reads). ``rotor_channel`` "pwm": motor outputs (for a PWM model) even where ESC RPM exists."""
    from monitor.model.calibrate import calibrate_logs

    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    by_af: dict[str, list[Path]] = {}
    for lab in list_flights(data):
        if lab.healthy:
            by_af.setdefault(lab.airframe, []).append(lab.log_path)
    written = []
    for af, logs in sorted(by_af.items()):
        cal = calibrate_logs(logs[:per_airframe], rotor_channel=rotor_channel)
        cal.save(o / f"{af}.yaml")
        written.append(o / f"{af}.yaml")
    if not written:
        raise FdiError(f"no healthy flight in {data} to calibrate on")
    return written


def _cell(v: object) -> str:
    return fmt_value(v, " / ")


def table(reports: Sequence[str | Path]) -> str:
    """A markdown table of ``metrics.json`` (and the ridge baseline) of each report folder."""
    head = (
        "| report | flights | windows | split | per-rotor within 1 pt (%) | all rotors (%) "
        "| MAE (pt) | isolation (%) | false alarms /h | delay median / p90 (s) "
        "| 90 % coverage (%) | ridge: all rotors / isolation (%) |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in map(Path, reports):
        m = json.loads((r / "metrics.json").read_text())
        b = r / "baseline_metrics.json"
        base = json.loads(b.read_text()) if b.is_file() else None
        mae = m["per_rotor_mae_pt"]
        mae_mean = sum(mae) / len(mae) if mae and None not in mae else None
        d = m["detection_delay_s"]
        lines.append(
            f"| {r.name} | {m['n_flights']} | {m['n_windows']} | {m['split']} "
            f"| {_cell(m['per_rotor_acc_1pt'])} | {_cell(m['all_rotors_acc_1pt'])} "
            f"| {_cell(mae_mean)} | {_cell(m['isolation_acc'])} "
            f"| {_cell(m['healthy_false_alarm_per_hour'])} | {_cell(d['median'])} / {_cell(d['p90'])} "
            f"| {_cell(m['interval_coverage_90'])} "
            f"| {_cell(base['all_rotors_acc_1pt']) if base else 'n/a'} / "
            f"{_cell(base['isolation_acc']) if base else 'n/a'} |"
        )
    return "\n".join(lines)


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
    c.add_argument("--rotor-channel", choices=("auto", "rpm", "pwm"), default="auto")
    v = sub.add_parser("val-flights", help="link a flight split's validation flights")
    v.add_argument("data")
    v.add_argument("out")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--val-frac", type=float, default=0.15)
    v.add_argument("--test-frac", type=float, default=0.2)
    v.add_argument("--train-only", nargs="*", default=["wide-"], help="flight-name prefixes")
    r = sub.add_parser("record-flights", help="record a model's training and validation flights")
    r.add_argument("model")
    r.add_argument("data")
    r.add_argument("--write", action="store_true")
    t = sub.add_parser("table", help="markdown table of report folders")
    t.add_argument("reports", nargs="+")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if args.cmd == "record-flights":
            print(json.dumps(record_flights(args.model, args.data, args.write)))
        elif args.cmd == "table":
            print(table(args.reports))
        elif args.cmd == "val-flights":
            names = val_flights(
                args.data, args.out, args.seed, args.val_frac, args.test_frac, args.train_only
            )
            print(f"{args.out}: {len(names)} validation flights")
        elif args.cmd == "merge":
            out = merge(args.out, args.parts)
            n = sum(1 for p in out.iterdir() if p.suffix in LOG_SUFFIXES)
            print(f"{out}: {n} flights")
        else:
            files = calibrate_airframes(args.data, args.out, args.per_airframe, args.rotor_channel)
            print(f"{args.out}: {len(files)} airframe calibrations")
    except FdiError as exc:
        print(f"protocols: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
