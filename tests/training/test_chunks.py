"""Chunk training (``TrainConfig.chunk``): a compact network computes the windows of a stretch of
flight in one pass (the few outputs that read a window's padding for each window), the same
function as window by window, and the training loop feeds it every training window, cut from the
states the windows share."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from monitor.errors import ConfigError, FdiError
from training.export import export_run
from training.model import STRIDE, build_model, cg_basis, model_args
from training.train import TrainConfig, chunk_windows, fit, load_run

ROTORS = list(range(12, 18))
EXTRA = {
    "feature_index": [3, 4, 6, 7, 8, 9, 10, 11],
    "rotor_offset": 4500.0,
    "rotor_scale": 400.0,
    "width": 16,
    "hidden": 24,
    "cg_basis": cg_basis("hexa-x"),
}


def chunk_net(**over: object) -> torch.nn.Module:
    torch.manual_seed(3)
    net = build_model("compact", model_args("compact", 100, 18, 6, ROTORS, EXTRA | over))
    with torch.no_grad():  # batch norm statistics that are not the identity
        net.train()
        net(torch.randn(64, 100, 18) * 2.0 + 0.3)
    return net.eval()


@pytest.mark.parametrize(
    "over", [{}, {"cg_basis": None, "feature_index": None}], ids=["cg-free", "all-columns"]
)
def test_forward_chunks_is_forward_on_each_window(over: dict[str, object]) -> None:
    net = chunk_net(**over)
    n = 9
    x = torch.randn(4, 100 + STRIDE * (n - 1), 18)
    windows = torch.stack([x[:, STRIDE * j : STRIDE * j + 100] for j in range(n)], 1)
    with torch.no_grad():
        mean, log_var = net.forward_chunks(x, n)
        want_mean, want_lv = net(windows.reshape(-1, 100, 18))
    assert mean.shape == (4 * n, 6)
    torch.testing.assert_close(mean, want_mean, atol=1e-5, rtol=0)
    torch.testing.assert_close(log_var, want_lv, atol=1e-5, rtol=0)


def test_forward_chunks_refuses_what_it_cannot_compute() -> None:
    with pytest.raises(ValueError, match="states"):
        chunk_net().forward_chunks(torch.randn(1, 110, 18), 2)


def flight_windows(rng: np.random.Generator, n: int, t: int = 100, f: int = 3) -> np.ndarray:
    states = rng.normal(size=(t + STRIDE * (n - 1), f)).astype(np.float32)
    return np.stack([states[STRIDE * k : STRIDE * k + t] for k in range(n)])


def test_chunk_windows_segments_and_every_window_in_an_epoch() -> None:
    rng = np.random.default_rng(0)
    a, b, c = flight_windows(rng, 23), flight_windows(rng, 11), flight_windows(rng, 3)
    z = np.concatenate([a, b, c])
    flight = np.r_[np.zeros(23), np.ones(11), np.full(3, 2)].astype(np.int32)
    t_end = np.r_[np.arange(23) * 0.8, np.arange(11) * 0.8, np.arange(3) * 0.8]
    t_end[30:34] += 5.0  # a gap in flight 1: rows 30-33 are a segment of their own
    ch = chunk_windows(z, flight, t_end, 0.8)
    assert ch.seg_len.tolist() == [23, 7, 4, 3]
    assert ch.states.shape[0] == sum(100 + STRIDE * (m - 1) for m in (23, 7, 4, 3))
    y = torch.arange(len(z), dtype=torch.float32)[:, None]
    seen: list[int] = []
    rng = np.random.default_rng(1)
    for _ in range(20):  # the same number of chunks every epoch, whatever the phase
        assert len(ch.starts(rng, 4)[0]) == ch.per_epoch(4) == 6 + 2 + 1
    for x, yb in ch.batches(rng, 4, 3, y):
        rows = yb[:, 0].long().reshape(x.shape[0], 4)
        for i in range(x.shape[0]):  # each chunk's windows are the training windows it names
            for j in range(4):
                assert torch.equal(
                    x[i, STRIDE * j : STRIDE * j + 100], torch.from_numpy(z[rows[i, j]])
                )
        seen += rows.reshape(-1).tolist()
    assert set(seen) == set(range(34))  # flight 2 (3 windows) is shorter than a chunk
    assert ch.unused(4) == 3


def test_chunk_windows_breaks_where_the_states_do_not_overlap() -> None:
    z = flight_windows(np.random.default_rng(2), 10)
    z[6, 0, 0] += 1.0  # window 6 is not window 5 shifted by STRIDE states
    ch = chunk_windows(z, np.zeros(10, np.int32), np.arange(10) * 0.8, 0.8)
    assert ch.seg_len.tolist() == [6, 4]
    with pytest.raises(FdiError, match="no training windows"):
        chunk_windows(z[:0], np.zeros(0, np.int32), np.zeros(0), 0.8)


@pytest.mark.parametrize(
    "over, match",
    [
        ({"model": "paper"}, "model compact"),
        ({"stride": 10}, "stride 8"),
        ({"split": "random"}, "random"),
        ({"skip_transition": True}, "every training window"),
        ({"chunk": 1}, "2 or more"),
    ],
)
def test_chunk_config_refuses_what_it_cannot_train(over: dict, match: str) -> None:
    cfg = {"model": "compact", "chunk": 4, "stride": STRIDE}
    with pytest.raises(ConfigError, match=match):
        TrainConfig.from_file(None, **(cfg | over))


def test_fit_in_chunks_exports_the_same_function(
    flights_dir: Path, tmp_path: Path, export_parity: Callable[..., None]
) -> None:
    torch.set_num_threads(1)
    cfg = TrainConfig(
        model="compact",
        epochs=2,
        stride=STRIDE,
        chunk=4,
        batch=16,
        threads=1,
        val_frac=0.2,
        test_frac=0.25,
        lr=3e-3,
        model_extra={
            "cg_free": True,
            "width": 8,
            "hidden": 8,
            "features": ["roll", "pitch", "u", "v", "w", "p", "q", "r"],
        },
    )
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    hist = json.loads((tmp_path / "run" / "history.json").read_text())
    assert len(hist) == 2 and all(
        np.isfinite(h["train_mse"]) and h["windows_per_s"] > 0 for h in hist
    )
    assert hist[1]["train_mse"] < hist[0]["train_mse"]
    run = load_run(tmp_path / "run")
    assert run.cfg.chunk == 4
    export_parity(tmp_path / "run", export_run(tmp_path / "run", tmp_path / "m.onnx"))


def test_chunks_refuse_a_network_that_reads_window_relative_columns(
    flights_dir: Path, tmp_path: Path
) -> None:
    """Position and yaw are taken relative to each window's first state: windows do not share
    them, so a chunk cannot hold them."""
    cfg = TrainConfig(
        model="compact",
        epochs=1,
        stride=STRIDE,
        chunk=4,
        threads=1,
        model_extra={"width": 8, "hidden": 8},
    )
    with pytest.raises(ConfigError, match="pn, pe, pd, yaw"):
        fit(flights_dir, tmp_path / "run", cfg, progress=False)


def test_a_config_made_in_code_is_checked_too() -> None:
    with pytest.raises(ConfigError, match="stride 8"):
        TrainConfig(model="compact", chunk=4, stride=10)
