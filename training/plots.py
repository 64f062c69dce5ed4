"""The evaluation report's figures (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _pyplot().close(fig)


def write_plots(
    out: Path,
    y: npt.NDArray[Any],
    pred: npt.NDArray[Any],
    confusion: Sequence[Sequence[int]],
    delays_s: Sequence[float],
    by_sev: Sequence[dict[str, Any]],
) -> None:
    """``damage_error.png``, ``confusion.png``, ``pred_vs_true.png``, ``error_by_severity.png``
    and ``detection_delay.png`` in ``out``."""
    damage_error_plot(out / "damage_error.png", y, pred)
    confusion_plot(out / "confusion.png", confusion, y.shape[1])
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 4.5))
    ax.scatter(100 * y.reshape(-1), 100 * pred.reshape(-1), s=2, alpha=0.3)
    top = max(1.0, float(100 * max(y.max(initial=0), pred.max(initial=0))))
    ax.plot([0, top], [0, top], "k--", lw=0.8)
    ax.set_xlabel("true severity (%)")
    ax.set_ylabel("predicted severity (%)")
    _save(fig, out / "pred_vs_true.png")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if by_sev:
        ax.bar([b["bin"] for b in by_sev], [b["mae_pt"] for b in by_sev])
        ax.tick_params(axis="x", rotation=45)
    ax.set_ylabel("MAE (points)")
    ax.set_xlabel("true severity")
    _save(fig, out / "error_by_severity.png")
    fig, ax = plt.subplots(figsize=(5, 3.2))
    if delays_s:
        ax.hist(delays_s, bins=20)
    ax.set_xlabel("detection delay (s), onset to first alert on the right rotor")
    ax.set_ylabel("faults")
    _save(fig, out / "detection_delay.png")


def damage_error_plot(path: Path, y: npt.NDArray[Any], pred: npt.NDArray[Any]) -> None:
    """The paper's per-rotor damage error over the test windows."""
    plt = _pyplot()
    r = y.shape[1]
    err = 100.0 * (pred - y)  # (W, R) points
    fig, axes = plt.subplots(r, 1, figsize=(8, 1.3 * r + 0.6), sharex=True, squeeze=False)
    for j in range(r):
        ax = axes[j, 0]
        ax.plot(err[:, j], lw=0.5)
        ax.axhspan(-1, 1, color="g", alpha=0.15)
        ax.set_ylabel(f"R{j + 1} (pt)")
    axes[-1, 0].set_xlabel("test window")
    fig.suptitle("damage error (predicted - true), band: +-1 point")
    _save(fig, path)


def confusion_plot(path: Path, confusion: Sequence[Sequence[int]], r: int) -> None:
    """The confusion matrix of the faulty rotor (healthy included), as % of each row."""
    plt = _pyplot()
    conf = np.asarray(confusion, dtype=float)
    rows = conf.sum(axis=1, keepdims=True)
    frac = np.divide(conf, rows, out=np.zeros_like(conf), where=rows > 0)
    labels = ["healthy"] + [f"R{j + 1}" for j in range(r)]
    fig, ax = plt.subplots(figsize=(5.5, 4.8))
    ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    for i in range(conf.shape[0]):
        for k in range(conf.shape[1]):
            if conf[i, k]:
                ax.text(k, i, f"{100 * frac[i, k]:.1f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(labels)), labels)
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title("faulty rotor (% of row)")
    _save(fig, path)
