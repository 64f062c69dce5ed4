"""Training throughput and onnxruntime latency of the two networks, measured in one run.

    .venv/bin/python benchmarks/bench_train.py [--seconds S] [--out FILE] [--shipped-only]

Training: windows per second of Adam steps (MSE + NLL, as ``training.train``) on random inputs,
torch on all cores, subnormals flushed (as ``training.train``). ``compact`` is the shipped RPM
model's member network (``training/configs/hexa-x-rpm.yaml``: width 96, head 192, blind to the
CG) with windows drawn one by one, 64 a step; ``compact_chunked`` the same network as that config
trains it (chunks of 8 consecutive windows of a flight, each convolution computed once per chunk
and the outputs that read a window's padding per window, ``CompactCNN.forward_chunks``, 512
windows a step); ``compact_w48`` the narrower default of ``CompactCNN``, for reference.
Inference: onnxruntime, one thread, one window per call (the daemon's case), milliseconds per
window (median of repeated calls). Targets: compact at least 50x paper's training
throughput, and 0.2 ms or less per window. Also the latency and size of every shipped
``models/*.onnx`` beside the paper CNN in interleaved rounds (``--shipped-only``: only those, in
seconds), and of a pair of ``compact``
members (an ensemble, as the RPM model is shipped) exported as one network (``FusedEnsemble``),
as two graphs side by side, and as one network with its convolutions left 1-D (without
``training.onnxform.conv2d_form``), in the same run.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
import yaml

from training.export import to_onnx
from training.model import STRIDE, build_model, count_parameters, flops, fused, model_args
from training.train import feature_columns

T, F, R = 100, 18, 6
ROUNDS = 10  # interleaved rounds of the ensemble-pair comparison


ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "training" / "configs"
FEATURES = tuple("pn pe pd roll pitch yaw u v w p q r".split()) + tuple(
    f"rotor{i}" for i in range(1, 7)
)
# (arch, config, windows drawn one by one at batch 64 instead of the config's chunks)
VARIANTS = {
    "paper": ("paper", None, False),
    "compact": ("compact", CONFIGS / "hexa-x-rpm.yaml", True),
    "compact_chunked": ("compact", CONFIGS / "hexa-x-rpm.yaml", False),
    "compact_w48": ("compact", None, False),
}


def rotor_normalisation() -> dict[str, float]:
    """The rotor channels' normalisation of the shipped RPM model (its metadata sidecar), which
    the share channels undo; typical values where no model is shipped yet."""
    meta = ROOT / "models" / "hexa-x-rpm.json"
    if not meta.is_file():
        return {"rotor_offset": 5000.0, "rotor_scale": 500.0}
    m = json.loads(meta.read_text())
    k = m["feature_names"].index("rotor1")
    return {"rotor_offset": float(m["norm_offset"][k]), "rotor_scale": float(m["norm_scale"][k])}


def variant_config(name: str) -> dict[str, Any]:
    _, path, windows = VARIANTS[name]
    cfg = dict(yaml.safe_load(path.read_text())) if path is not None else {}
    return cfg | {"chunk": 0, "batch": 64} if windows else cfg


def variant_args(name: str) -> tuple[str, dict[str, Any]]:
    arch = VARIANTS[name][0]
    extra = dict(variant_config(name).get("model_extra") or {})
    if "features" in extra:  # chosen by name, as training.train reads them
        extra["feature_index"] = feature_columns(extra.pop("features"), FEATURES)
    if arch == "compact":  # the log-share channels, as training.train enables them
        extra |= rotor_normalisation()
    return arch, model_args(arch, T, F, R, list(range(12, 18)), extra, frame="hexa-x")


def train_rate(name: str, seconds: float) -> float:
    """Training windows per second at the config's batch (and chunks)."""
    torch.manual_seed(0)
    model = build_model(*variant_args(name))
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    cfg = variant_config(name)
    batch, chunk = int(cfg.get("batch", 64)), int(cfg.get("chunk", 0))
    if chunk:  # batch // chunk chunks of chunk windows each, as training.train draws them
        x = torch.randn(max(1, batch // chunk), T + STRIDE * (chunk - 1), F)
        batch = x.shape[0] * chunk
    else:
        x = torch.randn(batch, T, F)
    y = torch.rand(batch, R)
    model.train()

    def forward() -> tuple[torch.Tensor, torch.Tensor]:
        return model.forward_chunks(x, chunk) if chunk else model(x)

    def step() -> None:
        mean, lv = forward()
        loss = torch.mean((mean - y) ** 2) + 0.1 * torch.mean(
            0.5 * (lv + (mean.detach() - y) ** 2 * torch.exp(-lv))
        )
        opt.zero_grad()
        loss.backward()
        opt.step()

    step()  # warm-up
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or n < 2:
        step()
        n += 1
    return n * batch / (time.perf_counter() - t0)


def infer_ms(name: str, seconds: float) -> tuple[float, int]:
    model = build_model(*variant_args(name)).eval()
    proto = to_onnx(model, T, F).SerializeToString()
    return session_ms(proto, seconds), len(proto)


def pair_ms(name: str, seconds: float) -> dict[str, float]:
    """Latency of an ensemble of two ``name`` members (as shipped) exported as one network
    (``FusedEnsemble``), as two graphs side by side (each member fused alone), and as one network
    with 1-D convolutions, in the same run: medians of interleaved rounds."""
    arch, args = variant_args(name)
    member = {"arch": arch, "args": args}
    pair = build_model("ensemble", {"members": [member, member]}).eval()
    apart = copy.deepcopy(pair)
    apart.members = torch.nn.ModuleList(fused(m) for m in pair.members)
    forms = {
        "one_network_ms": to_onnx(pair, T, F).SerializeToString(),
        "side_by_side_ms": to_onnx(apart, T, F).SerializeToString(),
        "one_network_conv1d_ms": to_onnx(pair, T, F, conv2d=False).SerializeToString(),
    }
    return interleaved_ms(forms, seconds)


def interleaved_ms(models: dict[str, bytes | str], seconds: float) -> dict[str, float]:
    """``session_ms`` of each model in ``ROUNDS`` interleaved rounds, the median of each: this
    machine's speed drifts by tens of percent over seconds, which one measurement after the
    other reads as a difference between the models."""
    rounds: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(ROUNDS):
        for k, proto in models.items():
            rounds[k].append(session_ms(proto, seconds / ROUNDS))
    return {k: round(float(np.median(v)), 4) for k, v in rounds.items()}


def session_ms(model: bytes | str, seconds: float) -> float:
    """Median onnxruntime latency of one window per call, one thread (the daemon's path)."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    f = int(sess.get_inputs()[0].shape[2])
    x = np.random.default_rng(0).normal(size=(1, T, f)).astype(np.float32)
    for _ in range(20):
        sess.run(None, {"x": x})
    times = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(times) < 20:
        t0 = time.perf_counter()
        sess.run(None, {"x": x})
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="per measurement")
    parser.add_argument("--out", default="bench_results/bench_train.json")
    parser.add_argument(
        "--shipped-only", action="store_true", help="only the latency of the shipped models/*.onnx"
    )
    args = parser.parse_args()
    threads = os.cpu_count() or 1
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)
    result: dict[str, Any] = {
        "host": platform.node(),
        "cpu_count": threads,
        "torch": torch.__version__,
        "onnxruntime": ort.__version__,
        "window": [T, F],
        "batch": 64,
    }
    shipped = [
        *sorted((ROOT / "models").glob("*.onnx")),
        *sorted((ROOT / "models" / "realistic").glob("*.onnx")),
        *sorted((ROOT / "models" / "experimental").glob("*.onnx")),
    ]
    paper = build_model(*variant_args("paper")).eval()
    names = {str(p.relative_to(ROOT / "models")): p for p in shipped}
    ms = interleaved_ms(  # the paper's CNN, the baseline, in the same rounds
        {k: str(p) for k, p in names.items()}
        | {"paper_cnn": to_onnx(paper, T, F).SerializeToString()},
        args.seconds / 2,
    )
    result["shipped"] = {
        k: {"onnx_bytes": p.stat().st_size, "onnxruntime_ms_per_window_1thread": ms[k]}
        for k, p in names.items()
    }
    result["shipped_ms_le_0.2"] = all(
        v["onnxruntime_ms_per_window_1thread"] <= 0.2 for v in result["shipped"].values()
    )
    paper_ms = ms["paper_cnn"]
    result["paper_ms_per_window_1thread"] = round(paper_ms, 4)
    for v in result["shipped"].values():
        v["over_paper"] = round(v["onnxruntime_ms_per_window_1thread"] / paper_ms, 4)
    if args.shipped_only:
        return _write(result, Path(args.out))
    for name in VARIANTS:
        model = build_model(*variant_args(name))
        ms, size = infer_ms(name, args.seconds / 2)
        result[name] = {
            "parameters": count_parameters(model),
            "multiply_adds": flops(model, T, F),
            "onnx_bytes": size,
            "train_windows_per_s": round(train_rate(name, args.seconds), 1),
            "onnxruntime_ms_per_window_1thread": round(ms, 4),
        }
    result["compact_pair"] = pair_ms("compact", args.seconds / 2)  # as shipped
    result["targets"] = targets(result)
    return _write(result, Path(args.out))


def targets(result: dict[str, Any]) -> dict[str, bool]:
    """Each variant's training throughput over paper's (written into ``result``) and the
    targets: 50x paper's throughput, 0.2 ms per window."""
    p, c, ch = result["paper"], result["compact"], result["compact_chunked"]
    for name in VARIANTS:
        if name != "paper":
            ratio = result[name]["train_windows_per_s"] / p["train_windows_per_s"]
            result[f"{name}_over_paper_train_throughput"] = round(ratio, 1)
    pair = result["compact_pair"]
    pair["side_by_side_over_one_network"] = round(
        pair["side_by_side_ms"] / pair["one_network_ms"], 2
    )
    pair["conv1d_over_conv2d_form"] = round(
        pair["one_network_conv1d_ms"] / pair["one_network_ms"], 2
    )
    return {
        "train_ratio_ge_50": result["compact_chunked_over_paper_train_throughput"] >= 50,
        "compact_ms_le_0.2": c["onnxruntime_ms_per_window_1thread"] <= 0.2,
        "compact_chunked_ms_le_0.2": ch["onnxruntime_ms_per_window_1thread"] <= 0.2,
        "compact_pair_ms_le_0.2": pair["one_network_ms"] <= 0.2,
    }


def _write(result: dict[str, Any], out: Path) -> int:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
