"""The non-neural baseline: ridge regression on window means (every report carries it).

Features of a window, from the normalised window ``z (T, F)``: a constant, the window mean of every
feature (rotor channels and trims: attitude, body velocities and rates), each rotor's deviation from
the rotor mean, and that deviation times the mean rotor level (the same damage shows as a larger
deviation at a higher throttle). One closed-form ridge fit per rotor; numpy only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]


def ridge_features(
    z: npt.NDArray[np.floating[Any]], rotor_index: Sequence[int]
) -> npt.NDArray[np.float64]:
    m = np.asarray(z, dtype=np.float64).mean(axis=1)  # (B, F)
    rot = m[:, list(rotor_index)]
    level = rot.mean(axis=1, keepdims=True)
    dev = rot - level
    return np.concatenate([np.ones((m.shape[0], 1)), m, dev, dev * level], axis=1)


@dataclass
class Ridge:
    weights: npt.NDArray[np.float64]  # (P, R)
    norm_offset: list[float]
    norm_scale: list[float]
    rotor_index: list[int]
    alpha: float

    def predict(self, x: npt.NDArray[np.floating[Any]], batch: int = 2048) -> F32:
        """Raw windows (B, T, F) -> severity (B, R), clipped to [0, 1]."""
        off = np.asarray(self.norm_offset, np.float32)
        inv = (1.0 / np.asarray(self.norm_scale)).astype(np.float32)
        out = []
        for s in range(0, x.shape[0], batch):
            z = (np.asarray(x[s : s + batch], np.float32) - off) * inv
            out.append(ridge_features(z, self.rotor_index) @ self.weights)
        r = self.weights.shape[1]
        y = np.concatenate(out) if out else np.zeros((0, r))
        return np.clip(y, 0.0, 1.0).astype(np.float32)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(
            json.dumps(
                {
                    "kind": "ridge",
                    "alpha": self.alpha,
                    "rotor_index": self.rotor_index,
                    "norm_offset": self.norm_offset,
                    "norm_scale": self.norm_scale,
                    "weights": self.weights.tolist(),
                }
            )
        )

    @classmethod
    def load(cls, path: str | Path) -> Ridge:
        d = json.loads(Path(path).read_text())
        return cls(
            np.asarray(d["weights"]),
            d["norm_offset"],
            d["norm_scale"],
            d["rotor_index"],
            float(d["alpha"]),
        )


def fit_ridge(
    ds: Any,
    idx: npt.NDArray[np.int64],
    norm_offset: list[float],
    norm_scale: list[float],
    alpha: float = 1e-3,
    chunk: int = 4096,
    load: Callable[[npt.NDArray[np.int64]], npt.NDArray[np.float32]] | None = None,
) -> Ridge:
    """Fit on windows ``idx`` of a ``training.dataset.Dataset`` (steady windows only)."""
    names = list(ds.feature_names)
    rotor_index = [names.index(f"rotor{i + 1}") for i in range(int(ds.meta["rotor_count"]))]
    idx = idx[~ds.transition[idx]]
    off = np.asarray(norm_offset, np.float32)
    inv = (1.0 / np.asarray(norm_scale)).astype(np.float32)
    gram: npt.NDArray[np.float64] | None = None
    rhs: npt.NDArray[np.float64] | None = None
    for s in range(0, idx.size, chunk):
        b = idx[s : s + chunk]
        xb = load(b) if load is not None else np.asarray(ds.x[b], np.float32)
        feats = ridge_features((xb - off) * inv, rotor_index)
        g, r = feats.T @ feats, feats.T @ ds.y[b].astype(np.float64)
        gram = g if gram is None else gram + g
        rhs = r if rhs is None else rhs + r
    assert gram is not None and rhs is not None
    reg = alpha * max(1, idx.size) * np.eye(gram.shape[0])
    reg[0, 0] = 0.0
    w = np.linalg.solve(gram + reg, rhs)
    return Ridge(w, list(norm_offset), list(norm_scale), rotor_index, alpha)
