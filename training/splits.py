"""Splits of a dataset's windows: ``split_by_flight`` (the default; no flight, or with
``by="airframe"`` no airframe, on two sides) and ``split_random`` (the paper's random window split,
only to compare with the paper)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import FdiError
from training.dataset import Dataset


@dataclass(frozen=True)
class Split:
    kind: str  # "flight" | "airframe" | "random"
    train: npt.NDArray[np.int64]  # window indices
    val: npt.NDArray[np.int64]
    test: npt.NDArray[np.int64]
    test_flights: tuple[str, ...]  # flight names with a window in test

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "train": int(self.train.size),
            "val": int(self.val.size),
            "test": int(self.test.size),
            "test_flights": list(self.test_flights),
        }


def split_flights(
    names: Sequence[str],
    groups: Sequence[str],
    val_frac: float,
    test_frac: float,
    seed: int,
    train_only: Sequence[str] = (),
) -> tuple[set[str], set[str], set[str]]:
    """Assign whole groups (flights or airframes) to train / val / test, deterministically.

    Flights whose name starts with one of ``train_only`` go to training and take no part in the
    draw, so adding them leaves the validation and test sides of the other flights as they were
    (extra training data, e.g. severities beyond the tested range, which keeps the upper end of
    that range inside the training distribution instead of on its edge).
    """
    extra = {n for n in names if any(n.startswith(p) for p in train_only)}
    uniq = sorted({g for n, g in zip(names, groups, strict=True) if n not in extra})
    rng = np.random.default_rng(seed)
    order = [uniq[i] for i in rng.permutation(len(uniq))]
    n_test = max(1, round(test_frac * len(uniq))) if test_frac > 0 else 0
    n_val = max(1, round(val_frac * len(uniq))) if val_frac > 0 else 0
    if n_test + n_val >= len(uniq):
        raise FdiError(f"{len(uniq)} groups are too few for a validation and a test split")
    test_g, val_g = set(order[:n_test]), set(order[n_test : n_test + n_val])
    tr, va, te = set(), set(), set()
    for n, g in zip(names, groups, strict=True):
        (tr if n in extra else te if g in test_g else va if g in val_g else tr).add(n)
    return tr, va, te


def split_by_flight(
    ds: Dataset,
    val_frac: float = 0.15,
    test_frac: float = 0.2,
    seed: int = 0,
    by: str = "flight",
    train_only: Sequence[str] = (),
) -> Split:
    names = [f["name"] for f in ds.flights]
    groups = [f["airframe"] for f in ds.flights] if by == "airframe" else names
    tr, va, te = split_flights(names, groups, val_frac, test_frac, seed, train_only)
    side = np.array([2 if n in te else 1 if n in va else 0 for n in names])[ds.flight]
    idx = np.arange(len(ds))
    return Split(
        by,
        idx[side == 0],
        idx[side == 1],
        idx[side == 2],
        tuple(sorted(te)),
    )


def split_random(
    ds: Dataset, val_frac: float = 0.1, test_frac: float = 0.2, seed: int = 0
) -> Split:
    """The paper's split: windows drawn at random (overlapping windows land on both sides)."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(ds))
    n_test, n_val = round(test_frac * len(ds)), round(val_frac * len(ds))
    test, val, train = perm[:n_test], perm[n_test : n_test + n_val], perm[n_test + n_val :]
    names = sorted({ds.flights[int(k)]["name"] for k in np.unique(ds.flight[test])})
    return Split("random", np.sort(train), np.sort(val), np.sort(test), tuple(names))


def make_split(
    ds: Dataset,
    kind: str,
    seed: int = 0,
    val_frac: float = 0.15,
    test_frac: float = 0.2,
    train_only: Sequence[str] = (),
) -> Split:
    if kind == "random":
        if train_only:
            raise FdiError("train_only needs a flight or airframe split, not random")
        return split_random(ds, val_frac, test_frac, seed)
    if kind in ("flight", "airframe"):
        return split_by_flight(ds, val_frac, test_frac, seed, by=kind, train_only=train_only)
    raise FdiError(f"unknown split {kind!r} (flight, airframe or random)")
