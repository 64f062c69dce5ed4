"""``fdi-train fit`` under ``torchrun --nproc_per_node 2`` (DistributedDataParallel, gloo on the
CPU): the same run as one process for the same seed and global batch, within a stated tolerance.

Batch norm takes the global batch's statistics on both ranks (training.distributed's
GlobalBatchNorm); dropout is off here, so no mask differs; what is left is the order of
floating-point sums. Tolerance: final train and validation MSE within 1 % relative (measured:
train MSE equal to 7 digits, validation MSE 0.06 % apart), and the two ranks' weights equal.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from training.train import load_run

TOLERANCE = 0.01  # relative, on the final train and validation MSE
CONFIG = """model: compact
model_extra: {dropout: 0.0, width: 16, hidden: 32}
epochs: 3
batch: 32
lr: 0.003
stride: 5
val_frac: 0.2
test_frac: 0.25
threads: 1
seed: 4
"""


def _env() -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith(("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_"))
    }
    env["OMP_NUM_THREADS"] = "1"
    return env


def _fit(cmd: list[str], timeout_s: float = 240) -> None:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=_env())
    assert res.returncode == 0, res.stderr[-3000:]


@pytest.mark.skipif(
    shutil.which("torchrun") is None and not (Path(sys.executable).parent / "torchrun").is_file(),
    reason="torchrun (torch) is not installed",
)
def test_two_ranks_train_as_one_process(flights_dir: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "ddp.yaml"
    cfg.write_text(CONFIG)
    args = ["fit", "--data", str(flights_dir), "--config", str(cfg), "--no-progress"]
    one, two = tmp_path / "one", tmp_path / "two"
    _fit([sys.executable, "-m", "training", *args, "--out", str(one)])
    torchrun = str(Path(sys.executable).parent / "torchrun")
    _fit(
        [
            torchrun,
            "--standalone",
            "--nproc_per_node",
            "2",
            "-m",
            "training",
            *args,
            "--out",
            str(two),
        ]
    )
    h1 = json.loads((one / "history.json").read_text())
    h2 = json.loads((two / "history.json").read_text())
    assert [h["epoch"] for h in h1] == [h["epoch"] for h in h2] == [1, 2, 3]
    for key in ("train_mse", "val_mse"):
        a, b = h1[-1][key], h2[-1][key]
        assert abs(a - b) <= TOLERANCE * a, (key, a, b)
    # rank 1 wrote its own copy of the run: the weights stayed in step
    r0 = load_run(two).model.state_dict()
    r1 = load_run(two / ".rank1").model.state_dict()
    for k in r0:
        torch.testing.assert_close(r0[k], r1[k], rtol=0, atol=1e-6)
