"""Several-rotor models compared as the daemon runs them, on their validation flights: the pair
(the vehicle's model with a several-rotor model beside it) on the flights with two or more
damaged rotors that every candidate validated on, never on a held-out set.

    .venv/bin/python benchmarks/eval_several_validation.py --data data/multi-train-xxl \
        --several runs/A/several.onnx runs/B/several.onnx [--model models/hexa-x-rpm.onnx] \
        [--out FILE.json]

Each candidate carries its gate level in its card (``training.severallevel --apply``). Every
valid state is judged by ``training.evaluate``'s judge (the daemon's published series, 1 s
average, the gate of ``monitor.model.several``). Figures per candidate: per rotor, the share of
states within 1 point of the true severity; all rotors within 1 point at once; damaged rotors of
5 % or more named in the flight's last valid state. Named here is a published estimate of 5 % or
more (the daemon's default warning level), read from the series; ``eval_multi_damage.py``, which
replays each log through the daemon, counts its SUSPECT and FAULT states instead, which also
carry the decision's persistence and hysteresis. The two compare candidates alike, not with each
other.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from monitor.decision import DecisionConfig
from monitor.model.infer import Model, read_metadata
from training.dataset import list_flights
from training.evaluate import InFlightTally, Selection, load_model, make_judge, published_series
from training.fleet import iter_log_windows

NAMED = 0.05


def validation_flights(candidates: list[Path]) -> set[str]:
    """The flights every candidate validated on."""
    sets = [set(read_metadata(c).val_flights) for c in candidates]
    return set.intersection(*sets)


def score(
    model_path: Path, model: Model, several: Path, data: Path, names: set[str]
) -> dict[str, Any]:
    """The pair's figures on the flights of ``data`` named in ``names`` with two or more faults;
    ``model``: the vehicle's model, loaded from ``model_path``."""
    flights = [f for f in list_flights(data) if f.name in names and len(f.faults) >= 2]
    # validation flights of the candidate, not of the vehicle's model: judged, not held out
    sel = Selection(flights, "flight", True, {"check": "validation flights of the candidates"})
    j = make_judge(model_path, model, sel, None, None, DecisionConfig(), 2, None, None, several)
    r = model.meta.rotor_count
    within, states, all_in = np.zeros(r), 0, 0
    named = damaged = 0
    logs = [f.log_path for f in sel.flights]
    for lab, item in zip(sel.flights, iter_log_windows(logs, j.cfg, None), strict=True):
        tl, win = item.get()
        t_end = np.asarray(win.t_end_s, np.float64)
        pub, _ = published_series(j, lab.name, tl, win.x, t_end, None, InFlightTally())
        sev = pub[0]
        truth = lab.severity_at(t_end[: len(sev)])
        ok = np.isfinite(sev).all(axis=1)
        close = np.abs(sev - truth) <= 0.01
        within += close[ok].sum(axis=0)
        states += int(ok.sum())
        all_in += int(close[ok].all(axis=1).sum())
        valid = np.flatnonzero(ok)
        if valid.size:
            last = valid[-1]
            hurt = truth[last] >= NAMED
            damaged += int(hurt.sum())
            named += int((hurt & (sev[last] >= NAMED)).sum())
    return {
        "several": str(several),
        "level": read_metadata(several).several_level,
        "flights": len(flights),
        "states": states,
        "per_rotor_within_1pt_pct": [round(100 * w / max(states, 1), 1) for w in within],
        "all_rotors_within_1pt_pct": round(100 * all_in / max(states, 1), 1),
        "damaged_rotors_named_final": f"{named} / {damaged}",
    }


def main() -> int:
    logging.basicConfig(level=logging.WARNING)
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--data", type=Path, required=True, help="the candidates' training data")
    p.add_argument("--several", type=Path, nargs="+", required=True, help="candidate files")
    p.add_argument("--model", type=Path, default=Path("models/hexa-x-rpm.onnx"))
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    names = validation_flights(args.several)
    model = load_model(args.model, 2, True)
    out = {
        "model": str(args.model),
        "data": str(args.data),
        "candidates": [score(args.model, model, s, args.data, names) for s in args.several],
    }
    text = json.dumps(out, indent=1)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
