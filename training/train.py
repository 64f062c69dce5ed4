"""``fdi-train fit --data DIR --model compact|paper --out RUN [--config FILE] [--epochs N]``.

Builds (or opens) the dataset cache, splits it (by flight by default), fits normalisation on the
training windows only, trains with a progress bar, checkpoints every epoch (``RUN/ckpt.pt`` holds
the model arguments, the config, the normalisation and the optimiser, so a second call resumes and
``export`` rebuilds the network), saves the loss curves (``RUN/history.json``, ``RUN/loss.png``),
fits the interval gain on the validation flights and the ridge baseline (``RUN/baseline.json``).

Loss: MSE on the mean (the paper's loss) plus ``nll_weight`` times the Gaussian NLL of the
``log_var`` head with the mean detached; for ``paper`` also L2 1e-3 on the conv kernels.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import yaml

from monitor.errors import ConfigError, FdiError
from monitor.model.baseline import BaselineConfig
from monitor.model.infer import Z90
from training import distributed
from training.dataset import Dataset, build_dataset, read_label
from training.heldout import seen_flights
from training.model import ARCHS, STRIDE, build_model, model_args
from training.splits import Split, make_split
from training.symmetry import MODES as SYMMETRY_MODES
from training.symmetry import Augment, check_airframes, frame_symmetries

log = logging.getLogger(__name__)


@dataclass
class TrainConfig:
    model: str = "compact"
    model_extra: dict[str, Any] | None = None
    epochs: int = 30
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    l2: float = 0.0  # explicit L2 on the model's l2_parameters (paper: 1e-3)
    nll_weight: float = 0.1
    output_scale: float = 0.1  # the network predicts severity / output_scale
    seed: int = 0  # the split (and, without init_seed, the initialisation and batch order)
    # Initialisation and batch order only (the split stays cfg.seed's): ensemble members on the
    # same flights. None: cfg.seed.
    init_seed: int | None = None
    split: str = "flight"  # flight | airframe | random
    val_frac: float = 0.15
    test_frac: float = 0.2
    stride: int = 10
    window: int = 100
    rate_hz: float = 10.0
    rotor_channel: str = "auto"  # auto | rpm | pwm (pwm: motor outputs even where ESC RPM exists)
    threads: int = 0  # 0: all cores
    max_minutes: float = 0.0  # 0: no time budget
    max_train_windows: int = 0  # 0: all; else a random subset (the CPU budget)
    skip_transition: bool = False
    # Map every airframe onto share 1 with its own healthy baseline (monitor.model.calibrate, from its
    # healthy windows) before training: a model for calibrated use on unseen airframes.
    calibrate_airframes: bool = False
    # Map every flight onto share 1 with its own in-flight baseline (monitor.model.baseline, learnt from
    # its first steady states while its label reads below the baseline's limit) and train on the
    # flights that have one only: a model for after the daemon's in-flight baseline is learnt.
    calibrate_flights: bool = False
    # steady states each training flight's in-flight baseline learns from; recorded in the card,
    # the daemon learns its baseline from as many for this model (a short one carries the slow
    # wander of a real vehicle's motor shares into every estimate after it)
    baseline_steady_states: int = BaselineConfig.steady_states
    lr_schedule: str = "cosine"  # cosine | none
    # Flight-name prefixes (merged parts) that only ever train (training.dataset.split_flights).
    train_only: list[str] | None = None
    device: str = "auto"  # auto (CUDA when present, else the CPU) | cpu | cuda
    # Windows per chunk (0: windows drawn one by one). A chunk is ``chunk`` consecutive windows of
    # one flight, ``stride`` states apart, fed to a compact network as one stretch of states
    # (``CompactCNN.forward_chunks``: each convolution output computed once, not once per window
    # that holds it; a padded network computes the few outputs that read a window's padding for
    # each window); a step is ``batch // chunk`` chunks drawn at random. Needs ``stride`` equal
    # to ``training.model.STRIDE``.
    chunk: int = 0
    # Each training window read through a symmetry of the frame's layout drawn at random
    # (training.symmetry): none | mirror (the mirror through the nose) | all (every turn and
    # mirror that maps the layout onto itself). The validation windows are read as they are.
    symmetry: str = "none"

    def __post_init__(self) -> None:
        """Checked however the config is made (a file, ``fit``'s callers, a checkpoint)."""
        if self.model not in ARCHS:
            raise ConfigError(f"training config: model must be one of {ARCHS}, got {self.model!r}")
        if self.device not in DEVICES:
            raise ConfigError(
                f"training config: device must be one of {DEVICES}, got {self.device!r}"
            )
        if "feature_index" in (self.model_extra or {}):
            raise ConfigError(
                "training config: model_extra.feature_index: choose features by name "
                "(model_extra.features: [roll, pitch, ...])"
            )
        if self.symmetry not in SYMMETRY_MODES:
            raise ConfigError(
                f"training config: symmetry must be one of {SYMMETRY_MODES}, got {self.symmetry!r}"
            )
        if self.symmetry != "none" and self.chunk:
            raise ConfigError("training config: symmetry needs windows drawn one by one (chunk: 0)")
        if self.chunk < 0 or self.chunk == 1:
            raise ConfigError(
                f"training config: chunk must be 0 (off) or 2 or more, got {self.chunk}"
            )
        if self.chunk:
            why = []
            if self.model != "compact":
                why.append("model compact")
            if self.stride != STRIDE:
                why.append(f"stride {STRIDE} (the network's, not {self.stride})")
            if self.split == "random":
                why.append("a flight or airframe split (random windows make no chunks)")
            if self.skip_transition or self.max_train_windows:
                why.append("every training window (no skip_transition, no max_train_windows)")
            if why:
                raise ConfigError("training config: chunk needs " + "; ".join(why))

    @classmethod
    def from_file(cls, path: str | Path | None, **over: Any) -> TrainConfig:
        data: dict[str, Any] = {}
        if path is not None:
            try:
                loaded = yaml.safe_load(Path(path).read_text()) or {}
            except (OSError, yaml.YAMLError) as exc:
                raise ConfigError(f"training config {path}: {exc}") from None
            if not isinstance(loaded, dict):
                raise ConfigError(f"training config {path}: expected a mapping")
            data.update(loaded)
        data.update({k: v for k, v in over.items() if v is not None})
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError(f"training config: unknown key {key!r}")
        return cls(**data)


DEVICES = ("auto", "cpu", "cuda")


def training_device(name: str) -> torch.device:
    """``auto``: the first CUDA device when torch sees one, else the CPU; ``cuda`` insists."""
    if name == "cpu":
        return torch.device("cpu")
    if name not in DEVICES:
        raise ConfigError(f"device must be one of {DEVICES}, got {name!r}")
    if torch.cuda.is_available():
        return torch.device("cuda")
    if name == "cuda":
        raise ConfigError(
            f"device cuda: torch {torch.__version__} sees no CUDA device "
            "(a CPU build, or no driver); use --device auto or cpu"
        )
    return torch.device("cpu")


def fit_normalisation(
    x: npt.NDArray[np.float32], feature_names: Sequence[str]
) -> tuple[list[float], list[float]]:
    """Per-feature offset (mean) and scale (std) on training windows; rotor channels pooled so
    their differences keep one scale."""
    flat = np.asarray(x, dtype=np.float64).reshape(-1, x.shape[-1])
    off = flat.mean(axis=0)
    sc = flat.std(axis=0)
    rot = [i for i, n in enumerate(feature_names) if n.startswith("rotor")]
    if rot:
        off[rot] = flat[:, rot].mean()
        sc[rot] = flat[:, rot].std()
    sc = np.where(sc > 1e-6, sc, 1.0)
    return [float(v) for v in off], [float(v) for v in sc]


def set_threads(n: int) -> int:
    """Use ``n`` threads (0: all cores), with subnormal floats flushed to zero: weight decay
    drives weights toward zero, and on a CPU every multiply with a subnormal one takes a slow
    path (measured: epochs growing from 10 s to 80 s within 35 epochs)."""
    n = n if n > 0 else (os.cpu_count() or 1)
    torch.set_num_threads(n)
    torch.set_flush_denormal(True)
    return n


def _subsample(idx: npt.NDArray[np.int64], n: int, seed: int) -> npt.NDArray[np.int64]:
    if n <= 0 or idx.size <= n:
        return idx
    rng = np.random.default_rng(seed + 7)
    return np.sort(rng.choice(idx, size=n, replace=False))


def predict_torch(
    model: torch.nn.Module, z: npt.NDArray[np.float32], batch: int = 512
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    model.eval()
    device = next(model.parameters()).device
    means, lvs = [], []
    with torch.no_grad():
        for s in range(0, z.shape[0], batch):
            zb = torch.from_numpy(np.ascontiguousarray(z[s : s + batch])).to(device)
            m, lv = model(zb)
            means.append(m.cpu().numpy())
            lvs.append(lv.cpu().numpy())
    r = int(getattr(model, "n_rotors", 0) or model.mean.out_features)  # type: ignore[arg-type]
    if not means:
        return np.zeros((0, r), np.float32), np.zeros((0, r), np.float32)
    return np.concatenate(means), np.concatenate(lvs)


def interval_gain(
    err: npt.NDArray[np.float64], sigma: npt.NDArray[np.float64], coverage: float = 0.9
) -> float:
    """The factor ``g`` such that ``|err| <= Z90 * g * sigma`` holds for ``coverage`` of values."""
    ratio = np.abs(err) / np.maximum(Z90 * sigma, 1e-9)
    return float(np.quantile(ratio.reshape(-1), coverage)) if ratio.size else 1.0


@dataclass
class Run:
    """Everything a finished run knows (``RUN/ckpt.pt`` holds it)."""

    path: Path
    cfg: TrainConfig
    arch: str
    args: dict[str, Any]
    norm_offset: list[float]
    norm_scale: list[float]
    data_meta: dict[str, Any]
    split: dict[str, Any]
    interval_gain: float
    model: torch.nn.Module
    baseline_share: list[float]
    # the flights trained and validated on: {"train": {name: log SHA-256}, "val": {...}}
    seen_flights: dict[str, dict[str, str]]
    # the epoch whose weights ``model`` holds and its validation MSE (0, nan: no validation
    # windows, the last epoch kept)
    best_epoch: int = 0
    best_val: float = math.nan


def load_run(run_dir: str | Path) -> Run:
    p = Path(run_dir) / "ckpt.pt"
    if not p.is_file():
        raise FdiError(f"no checkpoint {p}")
    ck = torch.load(p, map_location="cpu", weights_only=False)
    model = build_model(ck["arch"], ck["args"])
    model.load_state_dict(ck.get("best_model") or ck["model"])
    model.eval()
    return Run(
        Path(run_dir),
        TrainConfig(**ck["config"]),
        ck["arch"],
        ck["args"],
        ck["norm_offset"],
        ck["norm_scale"],
        ck["data_meta"],
        ck["split"],
        float(ck.get("interval_gain", 1.0)),
        model,
        list(ck.get("baseline_share", [])),
        dict(ck.get("seen_flights") or {}),
        int(ck.get("best_epoch", 0)),
        float(ck.get("best_val", math.nan)),
    )


def _plot_history(history: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ep = [h["epoch"] for h in history]
    ax.plot(ep, [h["train_mse"] for h in history], label="train MSE")
    ax.plot(ep, [h["val_mse"] for h in history], label="val MSE")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (output units)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


@dataclass
class FitData:
    """What a run trains and validates on: the split, the normalised windows and targets (in
    output units), the calibrations applied and the network's arguments."""

    ds: Dataset
    split: Split
    seen: dict[str, dict[str, str]]
    train_idx: npt.NDArray[np.int64]
    rotor_index: list[int]
    cals: dict[str, Any]
    fcals: dict[int, Any] | None
    off: list[float]
    sc: list[float]
    args: dict[str, Any]
    ztr: npt.NDArray[np.float32]
    ytr: npt.NDArray[np.float32]
    zva: npt.NDArray[np.float32]
    yva: npt.NDArray[np.float32]

    def load(self, idx: npt.NDArray[np.int64]) -> npt.NDArray[np.float32]:
        """Raw windows ``idx``, calibrated as the run's."""
        return load_windows(self.ds, idx, self.cals, self.rotor_index, self.fcals)


@dataclass
class Progress:
    """A run's training state across epochs (and a resume)."""

    history: list[dict[str, float]] = field(default_factory=list)
    start_epoch: int = 0
    best_val: float = math.inf
    best_state: dict[str, Any] | None = None
    best_epoch: int = 0

    @classmethod
    def resumed(cls, resume: dict[str, Any] | None) -> Progress:
        if resume is None:
            return cls()
        return cls(
            resume["history"],
            int(resume["epoch"]),
            float(resume.get("best_val", math.inf)),
            resume.get("best_model"),
            int(resume.get("best_epoch", 0)),
        )


def fit(
    data_dir: str | Path,
    out: str | Path,
    cfg: TrainConfig,
    progress: bool = True,
    dataset: Dataset | None = None,
) -> Run:
    """Train ``cfg.model`` on ``data_dir``; resumes from ``out/ckpt.pt`` when present."""
    device = training_device(cfg.device)  # before the data: a missing GPU fails at once
    dctx = distributed.setup(device)  # under torchrun: this rank's device and shard
    distributed.check_config(dctx, cfg.batch, cfg.chunk)
    device, out = dctx.device, dctx.out_dir(Path(out))
    out.mkdir(parents=True, exist_ok=True)
    threads = set_threads(cfg.threads)
    init_seed = cfg.seed if cfg.init_seed is None else int(cfg.init_seed)
    torch.manual_seed(init_seed)
    ckpt_path = out / "ckpt.pt"
    resume = (
        torch.load(ckpt_path, map_location="cpu", weights_only=False)
        if ckpt_path.is_file()
        else None
    )
    fd = fit_data(data_dir, cfg, dataset, resume)
    log.info("training on %s", device)
    model = dctx.sync_batchnorm(build_model(cfg.model, fd.args)).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    state = Progress.resumed(resume)
    if resume is not None:
        model.load_state_dict(resume["model"])
        opt.load_state_dict(resume["optimizer"])
    train_epochs(model, opt, fd, cfg, state, dctx, ckpt_path, init_seed, progress)
    gain = finish_run(model, fd, cfg, state, out)
    log.info(
        "run %s: %d epochs, %d threads, interval gain %.3f", out, len(state.history), threads, gain
    )
    return load_run(out)


def fit_data(
    data_dir: str | Path, cfg: TrainConfig, dataset: Dataset | None, resume: dict[str, Any] | None
) -> FitData:
    """The split, its training windows (``skip_transition``, ``max_train_windows``, the
    calibrations), the normalisation and network arguments (a resumed run's own)."""
    ds = dataset or build_dataset(
        data_dir, None, cfg.rate_hz, cfg.window, cfg.stride, rotor_channel=cfg.rotor_channel
    )
    split = make_split(ds, cfg.split, cfg.seed, cfg.val_frac, cfg.test_frac, cfg.train_only or ())
    seen = seen_flights(ds, split, ds.meta["data_dir"])
    train_idx = split.train
    if cfg.skip_transition:
        train_idx = train_idx[~ds.transition[train_idx]]
    train_idx = _subsample(train_idx, cfg.max_train_windows, cfg.seed)
    names = ds.feature_names
    rotor_index = [names.index(f"rotor{i + 1}") for i in range(int(ds.meta["rotor_count"]))]
    cals = airframe_calibrations(ds) if cfg.calibrate_airframes else {}
    fcals = (
        flight_baselines(ds, rotor_index, cfg.baseline_steady_states)
        if cfg.calibrate_flights
        else None
    )
    train_idx = with_flight_baseline(ds, train_idx, fcals)
    xtr = load_windows(ds, train_idx, cals, rotor_index, fcals)
    if resume is not None:
        off, sc, args = resume["norm_offset"], resume["norm_scale"], resume["args"]
        log.info("resuming at epoch %d", resume["epoch"])
    else:
        off, sc = fit_normalisation(xtr, names)
        args = network_args(cfg, ds, off, sc, rotor_index)
    offa, inva = np.asarray(off, np.float32), (1.0 / np.asarray(sc)).astype(np.float32)
    ztr = (xtr - offa) * inva  # the same affine map on every state: overlaps stay equal
    del xtr
    val_idx = with_flight_baseline(ds, split.val[~ds.transition[split.val]], fcals)
    zva = (load_windows(ds, val_idx, cals, rotor_index, fcals) - offa) * inva
    return FitData(
        ds,
        split,
        seen,
        train_idx,
        rotor_index,
        cals,
        fcals,
        off,
        sc,
        args,
        ztr,
        ds.y[train_idx] / cfg.output_scale,
        zva,
        ds.y[val_idx] / cfg.output_scale,
    )


def network_args(
    cfg: TrainConfig, ds: Dataset, off: list[float], sc: list[float], rotor_index: list[int]
) -> dict[str, Any]:
    """The network's arguments: a compact network's derived rotor channels take the rotor
    normalisation and the effort's zero (``MOT_PWM_MIN``'s default for motor outputs)."""
    extra = dict(cfg.model_extra or {})
    if "features" in extra:
        extra["feature_index"] = feature_columns(extra.pop("features"), ds.feature_names)
    if cfg.model in ("compact", "shared"):
        extra.update(
            rotor_offset=off[rotor_index[0]],
            rotor_scale=sc[rotor_index[0]],
            effort_zero=1000.0 if ds.meta["rotor_channel"] == "pwm" else 0.0,
        )
    n_features = len(ds.feature_names)
    frame = str(ds.meta["frame"])
    return model_args(
        cfg.model, cfg.window, n_features, len(rotor_index), rotor_index, extra, frame=frame
    )


def feature_columns(features: Any, names: Sequence[str]) -> list[int]:
    """The columns of the features a config names (``model_extra.features``)."""
    if not isinstance(features, list) or not all(isinstance(f, str) for f in features):
        raise ConfigError("training config: model_extra.features must be a list of feature names")
    unknown = [f for f in features if f not in names]
    if unknown:
        raise ConfigError(
            f"training config: model_extra.features: no feature {', '.join(unknown)} "
            f"(the data's: {', '.join(names)})"
        )
    return [list(names).index(f) for f in features]


def epoch_batches(
    fd: FitData, cfg: TrainConfig
) -> tuple[Callable[[np.random.Generator], Iterator[tuple[torch.Tensor, torch.Tensor]]], int]:
    """One epoch's (inputs, targets) as a function of the batch order's generator (windows drawn
    one by one, or ``cfg.chunk`` consecutive windows at a time), and the steps per epoch."""
    yt = torch.from_numpy(fd.ytr.astype(np.float32))
    if cfg.chunk:
        cols = chunk_columns(fd.args, fd.ds.feature_names)
        dt_s = cfg.stride / cfg.rate_hz
        ds, idx = fd.ds, fd.train_idx
        chunks = chunk_windows(fd.ztr, ds.flight[idx], ds.t_end_s[idx], dt_s, cols)
        fd.ztr = np.zeros((0, 1, 1), np.float32)  # the chunks hold every training state once
        per_step = max(1, cfg.batch // cfg.chunk)
        log.info(
            "chunks of %d windows, %d per step: %d segments, %d windows in none (shorter "
            "than a chunk)",
            cfg.chunk,
            per_step,
            len(chunks.seg_len),
            chunks.unused(cfg.chunk),
        )

        def chunked(rng: np.random.Generator) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
            yield from chunks.batches(rng, cfg.chunk, per_step, yt)

        return chunked, max(1, math.ceil(chunks.per_epoch(cfg.chunk) / per_step))
    zt = torch.from_numpy(fd.ztr)
    augment = symmetry_augment(fd, cfg)

    def windows(rng: np.random.Generator) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        perm = torch.from_numpy(rng.permutation(len(fd.train_idx)))
        for s in range(0, len(perm), cfg.batch):
            b = perm[s : s + cfg.batch]
            if b.numel() < 2:
                continue
            yield augment(zt[b], yt[b], rng) if augment is not None else (zt[b], yt[b])

    return windows, max(1, math.ceil(len(fd.train_idx) / cfg.batch))


def symmetry_augment(fd: FitData, cfg: TrainConfig) -> Augment | None:
    """The training windows' augmentation by the layout's symmetries (``cfg.symmetry``), after
    checking that every training flight's airframe is as symmetric as its layout; ``None`` for
    ``symmetry: none``."""
    if cfg.symmetry == "none":
        return None
    ds = fd.ds
    symmetries = frame_symmetries(str(ds.meta["frame"]), cfg.symmetry)
    folder = Path(ds.meta["data_dir"])
    airframes = []
    for k in np.unique(ds.flight[fd.train_idx]):
        path = folder / f"{ds.flights[int(k)]['name']}.json"
        try:
            airframe = read_label(path).raw.get("airframe")
        except FdiError as e:
            raise ConfigError(f"symmetry: no airframe to check ({e})") from e
        if not isinstance(airframe, dict):
            raise ConfigError(f"symmetry: {path}: no airframe to check")
        airframes.append(airframe)
    check_airframes(airframes)
    log.info(
        "symmetry %s: %d symmetries of the %s layout",
        cfg.symmetry,
        len(symmetries),
        ds.meta["frame"],
    )
    return Augment(symmetries, ds.feature_names, fd.rotor_index, fd.off, fd.sc)


def lr_schedule(
    cfg: TrainConfig, first_step: int, total_steps: int, spent_s: float, t0: float
) -> Callable[[int], float]:
    """Cosine decay over the run, measured by steps or by the time budget, whichever ends first
    (so a run cut by its CPU budget still ends at a small learning rate)."""
    budget_s = 60.0 * cfg.max_minutes

    def factor(step: int) -> float:
        if cfg.lr_schedule != "cosine":
            return 1.0
        p = min(step + first_step, total_steps) / total_steps
        if budget_s > 0:
            p = max(p, (spent_s + time.monotonic() - t0) / budget_s)
        return 0.5 * (1 + math.cos(math.pi * min(p, 1.0)))

    return factor


def train_epochs(
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    fd: FitData,
    cfg: TrainConfig,
    state: Progress,
    dctx: distributed.DistContext,
    ckpt_path: Path,
    init_seed: int,
    progress: bool,
) -> None:
    """The epochs left, each scored on the validation windows and checkpointed; stops at the
    time budget (``cfg.max_minutes``). Under torchrun each rank trains on its shard of every
    batch through DistributedDataParallel (``dctx``)."""
    net = dctx.wrap(model)  # DistributedDataParallel under torchrun, else the model itself
    batches, steps_per_epoch = epoch_batches(fd, cfg)
    spent_s = float(state.history[-1]["seconds"]) if state.history else 0.0
    t0 = time.monotonic()
    first_step = state.start_epoch * steps_per_epoch
    factor = lr_schedule(cfg, first_step, steps_per_epoch * cfg.epochs, spent_s, t0)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
    rng = np.random.default_rng(init_seed + state.start_epoch)
    bar = _bar(cfg.epochs, state.start_epoch, progress and dctx.rank == 0)
    for epoch in range(state.start_epoch, cfg.epochs):
        tot, n = train_epoch(model, net, opt, sched, dctx.shard(batches(rng)), cfg, dctx)
        tot, n = dctx.sum(tot, n)  # over the ranks
        mva, _ = predict_torch(model, fd.zva)
        val_mse = float(np.mean((mva - fd.yva) ** 2)) if fd.yva.size else float("nan")
        elapsed = spent_s + time.monotonic() - t0
        if not val_mse >= state.best_val:  # NaN (no validation windows) keeps the last epoch
            state.best_val, state.best_epoch = val_mse, epoch + 1
            state.best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
        per_s = n / max((time.monotonic() - t0) / (epoch + 1 - state.start_epoch), 1e-9)
        state.history.append(
            {
                "epoch": epoch + 1,
                "train_mse": tot / max(n, 1),
                "val_mse": val_mse,
                "seconds": elapsed,
                "windows_per_s": per_s,
            }
        )
        save_checkpoint(ckpt_path, model, opt, fd, cfg, state, epoch + 1)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(train=f"{tot / max(n, 1):.4f}", val=f"{val_mse:.4f}")
        else:
            log.info("epoch %d train %.5f val %.5f", epoch + 1, tot / max(n, 1), val_mse)
        over_budget = cfg.max_minutes > 0 and dctx.any(elapsed > 60.0 * cfg.max_minutes)
        if over_budget and epoch + 1 < cfg.epochs:
            log.info("time budget of %.1f min reached after epoch %d", cfg.max_minutes, epoch + 1)
            break
    if bar is not None:
        bar.close()


def train_epoch(
    model: torch.nn.Module,
    net: torch.nn.Module,
    opt: torch.optim.Optimizer,
    sched: Any,
    batches: Iterator[tuple[torch.Tensor, torch.Tensor]],
    cfg: TrainConfig,
    dctx: distributed.DistContext,
) -> tuple[float, int]:
    """One pass over this rank's training windows: MSE plus ``nll_weight`` times the Gaussian
    NLL of the log-variance head (on the detached mean), plus ``l2``; returns (summed MSE,
    windows). ``net`` is ``model`` itself, or its DistributedDataParallel wrapper."""
    device = dctx.device
    model.train()
    l2_params = model.l2_parameters() if hasattr(model, "l2_parameters") else []
    tot, n = 0.0, 0
    for xb, yb in batches:
        xb, yb = xb.to(device), yb.to(device)
        mean, log_var = model.forward_chunks(xb, cfg.chunk) if cfg.chunk else net(xb)
        mse = torch.mean((mean - yb) ** 2)
        lv = log_var.clamp(-12.0, 8.0)
        nll = torch.mean(0.5 * (lv + (mean.detach() - yb) ** 2 * torch.exp(-lv)))
        loss = mse + cfg.nll_weight * nll
        if cfg.l2 > 0 and l2_params:
            loss = loss + cfg.l2 * sum(torch.sum(w**2) for w in l2_params)
        opt.zero_grad(set_to_none=True)
        dctx.scaled(loss, yb.shape[0]).backward()
        opt.step()
        sched.step()
        tot += mse.item() * yb.shape[0]
        n += yb.shape[0]
    return tot, n


def save_checkpoint(
    path: Path,
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    fd: FitData,
    cfg: TrainConfig,
    state: Progress,
    epoch: int,
) -> None:
    split = fd.split.describe() | {
        "seed": cfg.seed,
        "val_frac": cfg.val_frac,
        "test_frac": cfg.test_frac,
        "train_only": list(cfg.train_only or ()),
    }
    torch.save(
        {
            "arch": cfg.model,
            "args": fd.args,
            "config": asdict(cfg),
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "epoch": epoch,
            "history": state.history,
            "best_model": state.best_state,
            "best_val": state.best_val,
            "best_epoch": state.best_epoch,
            "norm_offset": fd.off,
            "norm_scale": fd.sc,
            "data_meta": _data_meta(fd.ds),
            "split": split,
            "seen_flights": fd.seen,
        },
        path,
    )


def finish_run(
    model: torch.nn.Module, fd: FitData, cfg: TrainConfig, state: Progress, out: Path
) -> float:
    """The best epoch on the validation flights, its interval gain on them (steady windows),
    the baseline shares, the loss curves, the ridge baseline; returns the gain."""
    if state.best_state is not None:
        model.load_state_dict(state.best_state)
        log.info("best validation MSE %.5f at epoch %d", state.best_val, state.best_epoch)
    mva, lva = predict_torch(model, fd.zva)
    sigma = np.exp(0.5 * lva.astype(np.float64))
    gain = interval_gain(mva - fd.yva, sigma) if fd.yva.size else 1.0
    ckpt_path = out / "ckpt.pt"
    ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    ck["interval_gain"] = gain
    calibrated = bool(fd.cals) or fd.fcals is not None
    ck["baseline_share"] = (
        [1.0] * len(fd.rotor_index) if calibrated else training_baseline(fd.ds, fd.split.train)
    )
    ck["airframe_calibrations"] = {k: c.to_dict() for k, c in fd.cals.items()}
    torch.save(ck, ckpt_path)
    (out / "history.json").write_text(json.dumps(state.history, indent=1))
    _plot_history(state.history, out / "loss.png")
    from training.baseline import fit_ridge

    ridge = fit_ridge(fd.ds, fd.train_idx, fd.off, fd.sc, load=fd.load)
    ridge.save(out / "baseline.json")
    (out / "config.yaml").write_text(yaml.safe_dump(asdict(cfg), sort_keys=False))
    return gain


@dataclass
class Chunks:
    """The training windows as stretches of consecutive states (``chunk`` training).

    A segment is a run of windows of one flight, each ``STRIDE`` states after the one before
    (checked on the states themselves, so a gap in a log starts a new segment); its states are
    stored once, end to end in ``states``. Window ``j`` of segment ``g`` is training row
    ``seg_row[g] + j`` and starts at state ``seg_state[g] + STRIDE j``.
    """

    states: torch.Tensor  # (S, F)
    seg_row: npt.NDArray[np.int64]  # (G,)
    seg_state: npt.NDArray[np.int64]  # (G,)
    seg_len: npt.NDArray[np.int64]  # (G,) windows
    window: int

    def unused(self, n: int) -> int:
        return int(self.seg_len[self.seg_len < n].sum())

    def per_epoch(self, n: int) -> int:
        """Chunks of ``n`` windows in an epoch (``starts``: ``ceil(m / n)`` of a segment of
        ``m``, every epoch the same number, which the learning-rate schedule counts on)."""
        ok = self.seg_len >= n
        return int((-(-self.seg_len[ok] // n)).sum())

    def starts(self, rng: np.random.Generator, n: int) -> tuple[npt.NDArray[np.int64], ...]:
        """Every window of every segment of ``m >= n`` windows in one of ``ceil(m / n)`` chunks:
        they tile the segment from a random phase (the first and last clipped to its ends, so
        only they overlap), so each epoch cuts elsewhere."""
        rows, states = [], []
        for g in np.flatnonzero(self.seg_len >= n):
            m = int(self.seg_len[g])
            q = -(-m // n)
            phase = int(rng.integers(q * n - m + 1))
            first = np.clip(np.arange(q) * n - phase, 0, m - n)
            rows.append(self.seg_row[g] + first)
            states.append(self.seg_state[g] + STRIDE * first)
        if not rows:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(rows), np.concatenate(states)

    def batches(self, rng: np.random.Generator, n: int, per_step: int, y: torch.Tensor) -> Any:
        """One epoch of ``(x (B, T + STRIDE (n - 1), F), y (B n, R))``, chunks shuffled."""
        rows, states = self.starts(rng, n)
        order = rng.permutation(len(rows))
        span = torch.arange(self.window + STRIDE * (n - 1))
        offs = torch.arange(n)
        for s in range(0, len(order), per_step):
            b = order[s : s + per_step]
            x = self.states[torch.from_numpy(states[b])[:, None] + span]
            yield x, y[(torch.from_numpy(rows[b])[:, None] + offs).reshape(-1)]


def chunk_columns(args: dict[str, Any], names: Sequence[str]) -> list[int]:
    """The input columns a compact network reads, which must not be relative to each window's
    first state (position and yaw are, ``monitor.pipeline.window.relative_into``): chunks share states."""
    from monitor.pipeline.resample import POSITION_IDX, YAW_IDX

    cols = sorted(set(args.get("feature_index") or range(len(names))) | set(args["rotor_index"]))
    relative = [names[i] for i in cols if i in (*POSITION_IDX, YAW_IDX)]
    if relative:
        raise ConfigError(
            f"chunk: the network reads {', '.join(relative)}, which each window takes relative "
            "to its first state; leave them out of model_extra feature_index"
        )
    return cols


def chunk_windows(
    z: npt.NDArray[np.float32],
    flight: npt.NDArray[np.int32],
    t_end_s: npt.NDArray[np.float64],
    period_s: float,
    columns: Sequence[int] | None = None,
) -> Chunks:
    """``z (N, T, F)``, windows in dataset order, as ``Chunks``: consecutive rows join a segment
    when they are of one flight, ``period_s`` apart and overlap state for state in ``columns``
    (default all; the others, which the network does not read, hold each window's last states)."""
    n, t, f = z.shape
    cols = list(range(f)) if columns is None else list(columns)
    if n == 0:
        raise FdiError("chunk: no training windows")
    if t <= STRIDE:
        raise FdiError(f"chunk: windows of {t} states do not overlap at stride {STRIDE}")
    joined = (
        (flight[1:] == flight[:-1])
        & (np.abs(np.diff(t_end_s) - period_s) < 1e-3 * period_s)
        & np.all(z[1:, : t - STRIDE][..., cols] == z[:-1, STRIDE:][..., cols], axis=(1, 2))
    )
    first = np.r_[0, np.flatnonzero(~joined) + 1].astype(np.int64)
    length = np.diff(np.r_[first, n]).astype(np.int64)
    parts, seg_state, at = [], [], 0
    for r0, m in zip(first, length, strict=True):
        parts += [z[r0], z[r0 + 1 : r0 + m, t - STRIDE :].reshape(-1, f)]
        seg_state.append(at)
        at += t + STRIDE * (int(m) - 1)
    states = torch.from_numpy(np.concatenate(parts).astype(np.float32, copy=False))
    return Chunks(states, first, np.asarray(seg_state, np.int64), length, t)


def airframe_calibrations(ds: Dataset) -> dict[str, Any]:
    """One ``monitor.model.calibrate.Calibration`` per airframe, from its healthy steady windows."""
    from monitor.model.calibrate import SteadyLimits, fit_calibration

    tail = max(1, int(ds.meta["stride"]))
    healthy = np.flatnonzero((ds.y.max(axis=1) == 0) & ~ds.transition)
    out: dict[str, Any] = {}
    airframes = np.array([f["airframe"] for f in ds.flights])[ds.flight]
    for af in sorted(set(airframes.tolist())):
        flights = []
        for k in np.unique(ds.flight[healthy][airframes[healthy] == af]):
            w = healthy[ds.flight[healthy] == k]
            states = np.asarray(ds.x[w][:, -tail:], np.float64).reshape(-1, ds.x.shape[-1])
            flights.append((states, ds.flights[int(k)]["name"]))
        try:
            out[af] = fit_calibration(
                flights,
                ds.feature_names,
                str(ds.meta["frame"]),
                str(ds.meta["rotor_channel"]),
                limits=SteadyLimits(min_states=20),
            )
        except FdiError as exc:
            raise FdiError(f"airframe {af}: no healthy baseline ({exc})") from None
    return out


def flight_baselines(
    ds: Dataset, rotor_index: Sequence[int], steady_states: int = BaselineConfig.steady_states
) -> dict[int, Any]:
    """Each flight's in-flight baseline (``monitor.model.baseline.InFlightBaseline``, fed the flight's
    windows in time order), the label standing in for the uncalibrated estimate the daemon guards
    it with; flights without one are left out."""
    from monitor.model.baseline import LEARNING, InFlightBaseline

    # the label is exact: a flight whose fault comes before its baseline is in is left out, not
    # learnt from the states before it (the daemon's partial rule; the shipped runs were so made)
    cfg = BaselineConfig(enabled=True, partial_min_states=0, steady_states=steady_states)
    out: dict[int, Any] = {}
    for k in range(len(ds.flights)):
        w = np.flatnonzero(ds.flight == k)
        w = w[np.argsort(ds.t_end_s[w], kind="stable")]
        bl = InFlightBaseline(
            cfg,
            str(ds.meta["frame"]),
            str(ds.meta["rotor_channel"]),
            ds.feature_names,
            rotor_index,
            float(ds.meta["rate_hz"]),
        )
        for i in w:
            if bl.observe(float(ds.t_end_s[i]), np.asarray(ds.x[i]), ds.y[i]) is not None:
                out[k] = bl.calibration
                break
            if bl.state != LEARNING:
                break
    log.info("in-flight baselines learnt on %d of %d flights", len(out), len(ds.flights))
    return out


def with_flight_baseline(
    ds: Dataset, idx: npt.NDArray[np.int64], flight_cals: dict[int, Any] | None
) -> npt.NDArray[np.int64]:
    """The windows ``idx`` of flights that have an in-flight baseline in ``flight_cals``; all of
    them when it is ``None`` (not training on flight-calibrated windows)."""
    if flight_cals is None:
        return idx
    return idx[np.isin(ds.flight[idx], list(flight_cals))]


def load_windows(
    ds: Dataset,
    idx: npt.NDArray[np.int64],
    cals: dict[str, Any],
    rotor_index: Sequence[int],
    flight_cals: dict[int, Any] | None = None,
) -> npt.NDArray[np.float32]:
    """Raw windows ``idx`` (copied out of the memory map), each airframe's calibration applied,
    or each flight's (``flight_cals``, by flight index: ``flight_baselines``)."""
    x = np.asarray(ds.x[idx], dtype=np.float32)
    if flight_cals:
        fl = ds.flight[idx]
        for k in np.unique(fl):
            m = fl == k
            x[m] = flight_cals[int(k)].apply(x[m], rotor_index)
        return x
    if not cals:
        return x
    airframes = np.array([f["airframe"] for f in ds.flights])[ds.flight[idx]]
    for af, cal in cals.items():
        m = airframes == af
        if m.any():
            x[m] = cal.apply(x[m], rotor_index)
    return x


def training_baseline(ds: Dataset, idx: npt.NDArray[np.int64]) -> list[float]:
    """The healthy rotor shares of the training airframe(s): ``monitor.model.calibrate`` on the last
    ``stride`` states of every healthy training window (so each state counts once)."""
    from monitor.model.calibrate import SteadyLimits, fit_calibration

    healthy = idx[(ds.y[idx].max(axis=1) == 0) & ~ds.transition[idx]]
    tail = max(1, int(ds.meta["stride"]))
    flights = []
    for k in np.unique(ds.flight[healthy]):
        w = healthy[ds.flight[healthy] == k]
        states = np.asarray(ds.x[w][:, -tail:], np.float64).reshape(-1, ds.x.shape[-1])
        flights.append((states, ds.flights[int(k)]["name"]))
    try:
        cal = fit_calibration(
            flights,
            ds.feature_names,
            str(ds.meta["frame"]),
            str(ds.meta["rotor_channel"]),
            limits=SteadyLimits(min_states=20),
        )
    except FdiError as exc:
        log.warning("no training baseline: %s", exc)
        return []
    return [float(v) for v in cal.share]


def _data_meta(ds: Dataset) -> dict[str, Any]:
    keys = (
        "frame",
        "rotor_channel",
        "rotor_count",
        "feature_names",
        "rate_hz",
        "window",
        "stride",
        "manifest_hash",
        "data_dir",
        "n_windows",
    )
    return {k: ds.meta[k] for k in keys} | {"n_flights": len(ds.flights)}


def _bar(total: int, initial: int, progress: bool) -> Any:
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="epochs", unit="epoch")


def test_split(ds: Dataset, split_info: dict[str, Any]) -> Split:
    """The split a run recorded, rebuilt on ``ds`` (the same data)."""
    return make_split(
        ds,
        split_info["kind"],
        int(split_info["seed"]),
        float(split_info["val_frac"]),
        float(split_info["test_frac"]),
        split_info.get("train_only") or (),
    )


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train fit", description="Train a severity model.")
    parser.add_argument("--data", required=True, help="folder of NAME.bin + NAME.json")
    parser.add_argument("--model", choices=ARCHS, default=None)
    parser.add_argument("--out", required=True, help="run folder (resumed if it has ckpt.pt)")
    parser.add_argument("--config", default=None, help="YAML training config")
    parser.add_argument("--epochs", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument(
        "--init-seed",
        type=int,
        default=None,
        help="initialisation and batch order only (ensemble members)",
    )
    parser.add_argument("--split", choices=("flight", "airframe", "random"), default=None)
    parser.add_argument("--max-minutes", type=float, default=None)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (0: all cores)")
    parser.add_argument(
        "--device",
        choices=DEVICES,
        default=None,
        help="auto (default): CUDA when present, else the CPU",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(list(argv))
    cfg = TrainConfig.from_file(
        args.config,
        model=args.model,
        epochs=args.epochs,
        seed=args.seed,
        init_seed=args.init_seed,
        split=args.split,
        max_minutes=args.max_minutes,
        threads=args.threads,
        device=args.device,
    )
    run = fit(args.data, args.out, cfg, progress=not args.no_progress)
    last = json.loads((run.path / "history.json").read_text())[-1]
    kept_epoch, kept_val = run.best_epoch, run.best_val  # the epoch fit kept
    if not kept_epoch:  # no validation windows: fit keeps the last epoch
        kept_epoch, kept_val = last["epoch"], last["val_mse"]
    print(
        f"{run.path}: {cfg.model}, {last['epoch']} epochs, kept epoch {kept_epoch} "
        f"(val MSE {kept_val:.5f}; last {last['val_mse']:.5f}), "
        f"interval gain {run.interval_gain:.3f}"
    )
    return 0
