"""Which flights a model has seen: its training and validation flights, by name and by the SHA-256
of their logs, recorded in its metadata (``ModelMeta.train_flights``, ``val_flights``), and the
check that refuses to score any of them as held out."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from monitor.errors import FdiError
from training.dataset import FlightLabel

log = logging.getLogger(__name__)

SHOWN = 8  # flights named in a refusal


def log_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a log file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def side_flights(ds: Any, idx: Any, data_dir: str | Path) -> dict[str, str]:
    """Name -> log SHA-256 of the flights with a window among ``idx`` of dataset ``ds``."""
    d = Path(data_dir)
    out = {}
    for k in sorted(int(v) for v in np.unique(ds.flight[idx])):
        fl = ds.flights[k]
        out[str(fl["name"])] = log_sha256(d / str(fl["log"]))
    return out


def seen_flights(ds: Any, split: Any, data_dir: str | Path) -> dict[str, dict[str, str]]:
    """The flights a run trains and validates on (``training.splits.Split``): {"train": ...,
    "val": ...}, each name -> log SHA-256."""
    return {
        "train": side_flights(ds, split.train, data_dir),
        "val": side_flights(ds, split.val, data_dir),
    }


def seen_by(
    labels: Sequence[FlightLabel], train: Mapping[str, str], val: Mapping[str, str]
) -> dict[str, str]:
    """Those of ``labels`` that are training or validation flights, by name or by their log's
    hash (where one is recorded): name -> why (``"trained on"``, ``"validated on, the log of NAME"``)."""
    by_hash = {h: ("trained on", n) for n, h in train.items() if h}
    by_hash.update({h: ("validated on", n) for n, h in val.items() if h and h not in by_hash})
    found = {}
    for lab in labels:
        if lab.name in train:
            found[lab.name] = "trained on"
        elif lab.name in val:
            found[lab.name] = "validated on"
        else:
            role, name = by_hash.get(log_sha256(lab.log_path), ("", ""))
            if role:
                found[lab.name] = f"{role}, the log of {name}"
    return found


def describe(found: Mapping[str, str]) -> str:
    """``"A (trained on), B (validated on) and 3 more"``."""
    items = [f"{n} ({why})" for n, why in found.items()]
    more = f" and {len(items) - SHOWN} more" if len(items) > SHOWN else ""
    return ", ".join(items[:SHOWN]) + more


def refuse_seen(
    labels: Sequence[FlightLabel], train: Mapping[str, str], val: Mapping[str, str], model: str
) -> None:
    """Raise ``FdiError`` naming the flights of ``labels`` that ``model`` was trained or validated
    on (by name or log hash): none of them may be scored as held out."""
    found = seen_by(labels, train, val)
    if found:
        raise FdiError(
            f"{len(found)} of the {len(labels)} flights to score are not held out from {model}: "
            + describe(found)
        )
