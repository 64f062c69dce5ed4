"""The figures of ``fdi-train evaluate``, from arrays of steady windows: accuracy within 1 point,
MAE, isolation, the all-zero predictor's floor, the flight bootstrap, misses by flight, error by
severity and the flight-variation confound. Severities are fractions in, percent (or points) out.

Isolation: among the windows with exactly one rotor at ``ISOLATION_MIN`` or more, the share where
the rotor estimated the most damaged is that rotor and its estimate is within ``ISOLATION_MIN``
of the truth (``|estimate - truth| < ISOLATION_MIN``): a predictor that names the right rotor at a
thousandth of its severity isolates nothing. ``ISOLATION_MIN`` is the daemon's detection
threshold (``DecisionConfig.warning_severity``, 5 %).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.decision import DecisionConfig
from training.dataset import FlightLabel

ISOLATION_MIN = DecisionConfig().warning_severity
SEVERITY_EDGES = (0.0, 0.005, 0.02, 0.05, 0.075, 0.10, 0.125, 0.15, 0.20, 0.25, 0.31)
FLIGHT_VARIATION = (
    "cg_shift_m",
    "payload_scale",
    "rho_kgm3",
    "soc0",
    "battery_r_scale",
    "noise_scale",
    "wind_mean_ned_mps",
)


@dataclass
class Scores:
    """Per-window arrays of one evaluation (steady and transition windows)."""

    y: list[npt.NDArray[np.float32]] = field(default_factory=list)
    pred: list[npt.NDArray[np.float32]] = field(default_factory=list)
    lo: list[npt.NDArray[np.float32]] = field(default_factory=list)
    hi: list[npt.NDArray[np.float32]] = field(default_factory=list)
    base: list[npt.NDArray[np.float32]] = field(default_factory=list)
    steady: list[npt.NDArray[np.bool_]] = field(default_factory=list)
    flight: list[npt.NDArray[np.int32]] = field(default_factory=list)
    refused: list[npt.NDArray[np.bool_]] = field(default_factory=list)  # out of the noise domain

    def cat(self, name: str) -> npt.NDArray[Any]:
        parts = getattr(self, name)
        return np.concatenate(parts) if parts else np.zeros((0,))


def accuracy_metrics(
    y: npt.NDArray[np.floating[Any]],
    pred: npt.NDArray[np.floating[Any]],
    threshold: float = ISOLATION_MIN,
) -> dict[str, Any]:
    """Accuracy, MAE, isolation and its confusion over steady windows (fractions in, percent
    out)."""
    r = y.shape[1] if y.ndim == 2 else 0
    if y.shape[0] == 0:
        return {
            "per_rotor_acc_1pt": [None] * r,
            "all_rotors_acc_1pt": None,
            "per_rotor_mae_pt": [None] * r,
            "isolation_acc": None,
            "isolation_confusion": [[0] * (r + 1) for _ in range(r + 1)],
        }
    err_pt = 100.0 * np.abs(pred - y)
    within, single, iso_ok = _hits(y, pred, threshold)
    iso = float(100.0 * iso_ok.sum() / single.sum()) if single.any() else None
    return {
        "per_rotor_acc_1pt": [round(float(v), 3) for v in 100.0 * within.mean(axis=0)],
        "all_rotors_acc_1pt": round(float(100.0 * within.all(axis=1).mean()), 3),
        "per_rotor_mae_pt": [round(float(v), 4) for v in err_pt.mean(axis=0)],
        "isolation_acc": None if iso is None else round(iso, 3),
        "isolation_confusion": confusion(y, pred, threshold),
    }


def confusion(
    y: npt.NDArray[np.floating[Any]], pred: npt.NDArray[np.floating[Any]], threshold: float
) -> list[list[int]]:
    """Counts of (true class, estimated class): 0 no rotor at ``threshold`` or more, else the
    most damaged rotor (1-based)."""
    r = y.shape[1]
    true_cls = np.where(y.max(axis=1) >= threshold, np.argmax(y, axis=1) + 1, 0)
    pred_cls = np.where(pred.max(axis=1) >= threshold, np.argmax(pred, axis=1) + 1, 0)
    conf = np.zeros((r + 1, r + 1), dtype=np.int64)
    np.add.at(conf, (true_cls, pred_cls), 1)
    return [[int(v) for v in row] for row in conf]


def zero_floor(y: npt.NDArray[np.floating[Any]]) -> dict[str, Any]:
    """What a predictor that always says 0 scores on the same steady windows: the floor that
    the accuracy figures stand on (every healthy (window, rotor) pair is within 1 point of 0)."""
    if y.shape[0] == 0:
        return {
            "per_rotor_acc_1pt": [None] * (y.shape[1] if y.ndim == 2 else 0),
            "all_rotors_acc_1pt": None,
            "isolation_acc": None,
        }
    m = accuracy_metrics(y, np.zeros_like(y))
    return {k: m[k] for k in ("per_rotor_acc_1pt", "all_rotors_acc_1pt", "isolation_acc")}


def within_1pt(err_pt: npt.NDArray[Any]) -> npt.NDArray[np.bool_]:
    """The accuracy figures' test: an error (in points) within 1 point."""
    return np.abs(err_pt) <= 1.0 + 1e-9


def _hits(
    y: npt.NDArray[np.floating[Any]], pred: npt.NDArray[np.floating[Any]], threshold: float
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Per window: each rotor within 1 point (W, R); exactly one rotor at ``threshold`` or more
    (W,); and that rotor estimated the most damaged, within ``threshold`` of its truth (W,)."""
    within = within_1pt(100.0 * (pred - y))
    single = (y >= threshold).sum(axis=1) == 1
    true_rotor = np.argmax(y, axis=1)
    rows = np.arange(y.shape[0])
    close = np.abs(pred[rows, true_rotor] - y[rows, true_rotor]) < threshold
    iso_ok = single & (np.argmax(pred, axis=1) == true_rotor) & close
    return within, single, iso_ok


def flight_bootstrap(
    y: npt.NDArray[np.floating[Any]],
    pred: npt.NDArray[np.floating[Any]],
    flight: npt.NDArray[np.integer[Any]],
    resamples: int = 2000,
    level: float = 0.95,
    seed: int = 0,
    threshold: float = ISOLATION_MIN,
) -> dict[str, Any] | None:
    """Percentile intervals of the accuracy figures over the scored flights drawn with
    replacement. A flight's windows share its payload, CG shift, wind and fault, so they are not
    independent samples; the flights are: this is the spread a new set of as many flights would
    show (steady windows in, percent out; ``None`` with fewer than two flights)."""
    ids, inv = np.unique(flight, return_inverse=True)
    n_f = ids.size
    if n_f < 2 or y.shape[0] == 0:
        return None
    within, single, iso_ok = _hits(y, pred, threshold)
    r = y.shape[1]
    windows = np.bincount(inv, minlength=n_f).astype(np.float64)  # (F,)
    hits = np.zeros((n_f, r))
    np.add.at(hits, inv, within)
    all_hits = np.bincount(inv, weights=within.all(axis=1), minlength=n_f)
    iso_n = np.bincount(inv, weights=single, minlength=n_f)
    iso_hits = np.bincount(inv, weights=iso_ok, minlength=n_f)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_f, size=(resamples, n_f))
    counts = np.stack([np.bincount(d, minlength=n_f) for d in draws]).astype(np.float64)
    tot = counts @ windows  # (B,)
    q = [(1.0 - level) / 2.0, (1.0 + level) / 2.0]

    def band(num: npt.NDArray[np.float64], den: npt.NDArray[np.float64]) -> list[Any]:
        ok = (den > 0).reshape(den.shape[0], -1)[:, 0]  # draws with any such window
        vals = 100.0 * num[ok] / den[ok]
        return [round(float(v), 3) for v in np.quantile(vals, q, axis=0).T.reshape(-1)]

    per_rotor = band(counts @ hits, tot[:, None])
    return {
        "level": level,
        "resamples": resamples,
        "flights": int(n_f),
        "per_rotor_acc_1pt": [per_rotor[2 * k : 2 * k + 2] for k in range(r)],
        "all_rotors_acc_1pt": band(counts @ all_hits, tot),
        "isolation_acc": band(counts @ iso_hits, counts @ iso_n) if iso_n.sum() > 0 else None,
    }


def coverage(y: npt.NDArray[Any], lo: npt.NDArray[Any], hi: npt.NDArray[Any]) -> float | None:
    if y.size == 0:
        return None
    return round(float(100.0 * np.mean((lo <= y + 1e-9) & (y <= hi + 1e-9))), 3)


def misses_by_flight(
    y: npt.NDArray[Any],
    pred: npt.NDArray[Any],
    flight: npt.NDArray[Any],
    names: Sequence[str],
    top: int = 5,
) -> list[list[dict[str, Any]]]:
    """Per rotor, the ``top`` flights with the most steady windows more than 1 point off (how
    many, and the flight's true severity and mean error on that rotor): whether a rotor's misses
    are one flight or many."""
    off = ~_hits(y, pred, ISOLATION_MIN)[0]  # the accuracy figures' own test
    out: list[list[dict[str, Any]]] = []
    for r in range(y.shape[1]):
        counts = np.bincount(flight[off[:, r]], minlength=len(names))
        rows = []
        for k in np.argsort(-counts, kind="stable")[:top]:
            if counts[k] == 0:
                break
            sel = flight == k
            rows.append(
                {
                    "flight": names[k],
                    "missed": int(counts[k]),
                    "windows": int(sel.sum()),
                    "max_severity_pct": round(100.0 * float(y[sel, r].max()), 2),
                    "mean_error_pt": round(100.0 * float((pred[sel, r] - y[sel, r]).mean()), 3),
                }
            )
        out.append(rows)
    return out


def flight_variation(flights: Sequence[FlightLabel]) -> npt.NDArray[np.float64]:
    """Each flight's drawn variation from its label (``FLIGHT_VARIATION``, vectors spread: CG
    x, y, z in mm first, then payload, air density, charge, battery resistance, noise, mean
    wind N, E, D), NaN where a label has none (real logs)."""
    out = np.full((len(flights), 11), np.nan)
    for k, lab in enumerate(flights):
        fl = lab.raw.get("flight") or {}
        try:
            row = np.concatenate(
                [np.ravel(np.asarray(fl[key], np.float64)) for key in FLIGHT_VARIATION]
            )
        except (KeyError, TypeError, ValueError):
            continue
        if row.shape == (11,):
            out[k] = row
            out[k, :3] *= 1000.0
    return out


def cg_confound(
    y: npt.NDArray[Any],
    pred: npt.NDArray[Any],
    variation: npt.NDArray[Any],
    flight: npt.NDArray[Any],
    min_windows: int = 50,
    seed: int = 0,
    deals: int = 10,
) -> dict[str, Any] | None:
    """How much of the error each flight's drawn variation explains (simulated flights, whose
    labels hold it; ``variation (W, 11)`` as ``flight_variation``, None where a flight has
    none). Per group of steady windows by the faulty rotor (0: none), each rotor's error is
    fitted by least squares as linear in the horizontal CG shift (x, y and a constant):
    ``r2_by_rotor``, the share of its variance so explained, ``pt_per_mm`` and the all-rotors
    accuracy with the fit removed; then the same with every variation of the flight. An oracle
    (fitted on the scored windows, from what no model is given): an upper bound on what knowing
    the CG, or the whole flight's variation, would be worth, beside the same with only each
    group's mean error removed. A group holds few flights (a dozen or two), so a fit of many
    numbers per flight explains some error by chance: ``..._shuffled`` is the same fit with the
    flights' variations dealt to other flights of the group (``flight (W,)``; the mean of
    ``deals`` deals), the figure to compare with."""
    if y.shape[0] == 0 or not np.isfinite(variation).all():
        return None
    rng = np.random.default_rng(seed)
    err = 100.0 * (pred - y).astype(np.float64)
    true_cls = np.where(y.max(axis=1) >= 0.005, np.argmax(y, axis=1) + 1, 0)
    fitted = {k: err.copy() for k in ("cg", "var", "bias")}
    fitted |= {k: np.repeat(err[None], deals, axis=0) for k in ("cg_sh", "var_sh")}
    groups = []
    for c in range(y.shape[1] + 1):
        m = true_cls == c
        if m.sum() >= min_windows:
            groups.append(_confound_group(c, m, err, variation, flight, fitted, rng, deals))
    return {
        "all_rotors_acc_1pt": _acc(err),
        "all_rotors_acc_1pt_cg_removed": _acc(fitted["cg"]),
        "all_rotors_acc_1pt_variation_removed": _acc(fitted["var"]),
        "all_rotors_acc_1pt_cg_removed_shuffled": _acc(fitted["cg_sh"]),
        "all_rotors_acc_1pt_variation_removed_shuffled": _acc(fitted["var_sh"]),
        "all_rotors_acc_1pt_bias_removed": _acc(fitted["bias"]),
        "groups": groups,
    }


def _acc(e: npt.NDArray[Any]) -> float:
    """All rotors within 1 point of errors ``e`` (W, R), or (deals, W, R): their mean."""
    return round(float(100.0 * within_1pt(e).all(axis=-1).mean()), 3)


def _fit_out(a: npt.NDArray[Any], e: npt.NDArray[Any]) -> tuple[npt.NDArray[Any], npt.NDArray[Any]]:
    """``e`` less its least-squares fit on ``a`` and a constant; the coefficients."""
    a = np.c_[a, np.ones(len(a))]
    coef, *_ = np.linalg.lstsq(a, e, rcond=None)
    return e - a @ coef, coef


def _scaled(z: npt.NDArray[Any]) -> npt.NDArray[Any]:
    return (z - z.mean(axis=0)) / np.maximum(z.std(axis=0), 1e-9)  # a constant column: 0


def _confound_group(
    c: int,
    m: npt.NDArray[np.bool_],
    err: npt.NDArray[Any],
    variation: npt.NDArray[Any],
    flight: npt.NDArray[Any],
    fitted: dict[str, npt.NDArray[Any]],
    rng: np.random.Generator,
    deals: int,
) -> dict[str, Any]:
    """One faulty-rotor group ``c`` (windows ``m``) of ``cg_confound``: its fits written into
    ``fitted`` (errors with each fit removed), its figures returned."""
    fitted["cg"][m], coef = _fit_out(variation[m, :2], err[m])
    fitted["var"][m], _ = _fit_out(_scaled(variation[m]), err[m])
    ids, first, inverse = np.unique(flight[m], return_index=True, return_inverse=True)
    for d in range(deals):
        dealt = variation[m][first][rng.permutation(len(ids))][inverse]
        fitted["cg_sh"][d, m], _ = _fit_out(dealt[:, :2], err[m])
        fitted["var_sh"][d, m], _ = _fit_out(_scaled(dealt), err[m])
    fitted["bias"][m] = err[m] - err[m].mean(axis=0)
    var = err[m].var(axis=0)
    r2 = np.where(var > 1e-12, 1.0 - fitted["cg"][m].var(axis=0) / np.maximum(var, 1e-12), 0.0)
    return {
        "faulty_rotor": c,
        "windows": int(m.sum()),
        "flights": len(ids),
        "all_rotors_acc_1pt": _acc(err[m]),
        "all_rotors_acc_1pt_cg_removed": _acc(fitted["cg"][m]),
        "all_rotors_acc_1pt_variation_removed": _acc(fitted["var"][m]),
        "all_rotors_acc_1pt_cg_removed_shuffled": _acc(fitted["cg_sh"][:, m]),
        "all_rotors_acc_1pt_variation_removed_shuffled": _acc(fitted["var_sh"][:, m]),
        "mean_error_pt": [round(float(v), 3) for v in err[m].mean(axis=0)],
        "r2_by_rotor": [round(float(v), 3) for v in r2],
        "pt_per_mm": [[round(float(v), 4) for v in row] for row in coef[:2].T],
    }


def by_severity(y: npt.NDArray[Any], pred: npt.NDArray[Any]) -> list[dict[str, Any]]:
    """Error of every (window, rotor) by true severity bin."""
    yt, pt = y.reshape(-1), pred.reshape(-1)
    rows = []
    for a, b in zip(SEVERITY_EDGES[:-1], SEVERITY_EDGES[1:], strict=True):
        m = (yt >= a) & (yt < b)
        if not m.any():
            continue
        e = 100.0 * np.abs(pt[m] - yt[m])
        rows.append(
            {
                "bin": f"{100 * a:g}-{100 * b:g} %",
                "n": int(m.sum()),
                "mae_pt": round(float(e.mean()), 3),
                "acc_1pt": round(float(100 * np.mean(e <= 1.0)), 2),
            }
        )
    return rows
