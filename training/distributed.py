"""``fdi-train fit`` under ``torchrun``: DistributedDataParallel, gloo on the CPU, nccl on GPUs.

``setup(device)`` reads torchrun's environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``,
``MASTER_ADDR``/``MASTER_PORT``); without it (a plain ``fdi-train fit``) it returns a
single-process context whose every method is the identity, so ``fit`` reads the same either way.

Under torchrun every rank builds the same data set and draws the same batch order (the same
seed), and takes its own rows of each global batch (``shard``: rank r takes rows r, r + W, ...).
Each rank's loss is weighted by its share of the global batch (``scaled``), so DDP's mean of the
ranks' gradients is the gradient of the global batch's mean loss, as in one process with the
same ``batch``. Batch norm takes its statistics over the global batch (``SyncBatchNorm`` on GPUs,
``GlobalBatchNorm`` on the CPU). What differs from one process: dropout draws its own masks per
rank, and floating-point sums run in another order. Rank 0 writes the run to ``out``; the others write theirs to
``out/.rank<r>/`` (the same run: the weights stay in step). Chunk training is single-process.
"""

from __future__ import annotations

import atexit
import logging
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from monitor.errors import ConfigError

log = logging.getLogger(__name__)


@dataclass
class DistContext:
    rank: int = 0
    world: int = 1
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    _global_n: int = 0

    @property
    def active(self) -> bool:
        return self.world > 1

    def out_dir(self, out: Path) -> Path:
        """Where this rank writes its run: ``out`` on rank 0."""
        return out if self.rank == 0 else out / f".rank{self.rank}"

    def wrap(self, model: torch.nn.Module) -> torch.nn.Module:
        """``model`` in DistributedDataParallel (itself in one process)."""
        if not self.active:
            return model
        from torch.nn.parallel import DistributedDataParallel

        ids = [self.device.index] if self.device.type == "cuda" else None
        return DistributedDataParallel(model, device_ids=ids)

    def sync_batchnorm(self, model: torch.nn.Module) -> torch.nn.Module:
        """Batch norm statistics over the global batch: ``SyncBatchNorm`` on GPUs, on the CPU
        :class:`GlobalBatchNorm` (torch's SyncBatchNorm has no CPU kernel)."""
        if not self.active:
            return model
        if self.device.type == "cuda":
            return torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
        import torch.distributed as dist

        return GlobalBatchNorm.convert(model, dist.new_group(backend="gloo"))

    def shard(self, batches: Iterable[tuple[Any, Any]]) -> Iterator[tuple[Any, Any]]:
        """This rank's rows of each global batch; a batch of fewer rows than ranks is left out
        (every rank must take part in every step)."""
        for xb, yb in batches:
            if not self.active:
                self._global_n = int(yb.shape[0])
                yield xb, yb
                continue
            if yb.shape[0] < self.world:
                continue
            self._global_n = int(yb.shape[0])
            yield xb[self.rank :: self.world], yb[self.rank :: self.world]

    def scaled(self, loss: torch.Tensor, local_n: int) -> torch.Tensor:
        """The local mean loss weighted so that DDP's mean over ranks is the global mean."""
        if not self.active:
            return loss
        return loss * (local_n * self.world / max(self._global_n, 1))

    def sum(self, *values: float) -> tuple[float, ...]:
        """Each value summed over the ranks (an epoch's loss total and window count)."""
        if not self.active:
            return values
        import torch.distributed as dist

        t = torch.tensor(values, dtype=torch.float64, device=self._comm_device())
        dist.all_reduce(t)
        return tuple(float(v) for v in t.cpu())

    def any(self, flag: bool) -> bool:
        """True on every rank when it is on one (a time budget spent: all ranks stop)."""
        return self.sum(float(flag))[0] > 0 if self.active else flag

    def _comm_device(self) -> torch.device:
        return self.device if self.device.type == "cuda" else torch.device("cpu")


class GlobalBatchNorm(torch.nn.modules.batchnorm._BatchNorm):
    """Batch norm whose training statistics are those of the global batch: each rank's sums
    and sums of squares are added over the ranks (a differentiable all-reduce on its own gloo
    group), so the ranks normalise as one process would over the whole batch."""

    def __init__(self, num_features: int, group: Any, **kw: Any) -> None:
        super().__init__(num_features, **kw)
        self.group = group

    def _check_input_dim(self, x: torch.Tensor) -> None:
        if x.dim() < 2:
            raise ValueError(f"expected at least 2D input, got {x.dim()}D")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return super().forward(x)
        from torch.distributed.nn.functional import all_reduce

        dims = [d for d in range(x.dim()) if d != 1]
        count = torch.tensor([x.numel() / x.shape[1]], dtype=x.dtype, device=x.device)
        stats = all_reduce(torch.cat([x.sum(dims), (x * x).sum(dims), count]), group=self.group)
        c = x.shape[1]
        n = stats[-1]
        mean = stats[:c] / n
        var = (stats[c : 2 * c] / n - mean * mean).clamp_min(0.0)
        if self.track_running_stats and self.running_mean is not None:
            assert self.running_var is not None and self.num_batches_tracked is not None
            with torch.no_grad():
                m = 0.1 if self.momentum is None else self.momentum
                self.running_mean.mul_(1 - m).add_(m * mean.detach())
                self.running_var.mul_(1 - m).add_(m * var.detach() * n / max(float(n) - 1, 1))
                self.num_batches_tracked.add_(1)
        shape = [1, c] + [1] * (x.dim() - 2)
        y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        return y

    @classmethod
    def convert(cls, module: torch.nn.Module, group: Any) -> torch.nn.Module:
        """``module`` with every batch norm layer made global (its parameters and buffers kept)."""
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            out = cls(
                module.num_features,
                group,
                eps=module.eps,
                momentum=module.momentum,
                affine=module.affine,
                track_running_stats=module.track_running_stats,
            )
            out.load_state_dict(module.state_dict())
            return out
        for name, child in module.named_children():
            module.add_module(name, cls.convert(child, group))
        return module


def setup(device: torch.device) -> DistContext:
    """The process group from torchrun's environment; a one-process context without it."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext(device=device)
    import torch.distributed as dist

    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if device.type == "cuda":
        if local >= torch.cuda.device_count():
            raise ConfigError(
                f"LOCAL_RANK {local}: only {torch.cuda.device_count()} CUDA devices here"
            )
        device = torch.device("cuda", local)
        torch.cuda.set_device(device)
    backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend)
        atexit.register(_finish)
    log.info("rank %d of %d on %s (%s)", rank, world, device, backend)
    return DistContext(rank, world, device)


def _finish() -> None:
    import torch.distributed as dist

    if dist.is_initialized():
        dist.destroy_process_group()


def check_config(ctx: DistContext, batch: int, chunk: int) -> None:
    if not ctx.active:
        return
    if chunk:
        raise ConfigError("chunk: chunk training runs in one process (not under torchrun)")
    if batch < 2 * ctx.world:
        raise ConfigError(f"batch {batch}: at least 2 windows per rank ({ctx.world} ranks)")
