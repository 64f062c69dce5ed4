"""Training throughput and onnxruntime latency of the two networks, measured in one run.

    .venv/bin/python benchmarks/bench_train.py [--seconds S] [--out FILE] [--shipped-only]

Training: windows per second of Adam steps at batch 64 (MSE + NLL, as ``training.train``) on random
windows, torch on all cores, subnormals flushed (as ``training.train``). ``compact`` is configured
as the shipped RPM model's members (``training/configs/hexa-x-rpm-cgfree.yaml``: width 96, head
192, blind to the CG); ``compact_w48`` is the narrower default of ``CompactCNN``, for reference.
Inference: onnxruntime, one thread, one window per call (the daemon's case), milliseconds per
window (median of repeated calls). Targets (issue 4): compact at least 50x
paper's training throughput, and 0.2 ms or less per window. Also the latency and size of every
shipped ``models/*.onnx`` (``--shipped-only``: only those, in seconds).
"""

from __future__ import annotations

import argparse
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
from training.model import build_model, count_parameters, flops, model_args

T, F, R = 100, 18, 6


ROOT = Path(__file__).resolve().parent.parent
SHIPPED_CONFIG = ROOT / "training" / "configs" / "hexa-x-rpm-cgfree.yaml"
# compact as the shipped models' members are configured (width, head, inputs), and the narrower
# width-48 default of CompactCNN for reference
VARIANTS = {"paper": ("paper", None), "compact": ("compact", "shipped"),
            "compact_w48": ("compact", "default")}  # fmt: skip


def rotor_normalisation() -> dict[str, float]:
    """The rotor channels' normalisation of the shipped RPM model (its metadata sidecar), which
    the share channels undo; typical values where no model is shipped yet."""
    meta = ROOT / "models" / "hexa-x-rpm.json"
    if not meta.is_file():
        return {"rotor_offset": 5000.0, "rotor_scale": 500.0}
    m = json.loads(meta.read_text())
    k = m["feature_names"].index("rotor1")
    return {"rotor_offset": float(m["norm_offset"][k]), "rotor_scale": float(m["norm_scale"][k])}


def variant_args(name: str) -> tuple[str, dict[str, Any]]:
    arch, which = VARIANTS[name]
    extra: dict[str, Any] = {}
    if which == "shipped":
        extra = dict(yaml.safe_load(SHIPPED_CONFIG.read_text())["model_extra"])
    if arch == "compact":  # the log-share channels, as training.train enables them
        extra |= rotor_normalisation()
    return arch, model_args(arch, T, F, R, list(range(12, 18)), extra, frame="hexa-x")


def train_rate(name: str, seconds: float, batch: int = 64) -> float:
    torch.manual_seed(0)
    model = build_model(*variant_args(name))
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    x = torch.randn(batch, T, F)
    y = torch.rand(batch, R)
    model.train()

    def step() -> None:
        mean, lv = model(x)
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
    parser.add_argument("--shipped-only", action="store_true",
                        help="only the latency of the shipped models/*.onnx")  # fmt: skip
    args = parser.parse_args()
    threads = os.cpu_count() or 1
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)
    result: dict[str, object] = {
        "host": platform.node(), "cpu_count": threads, "torch": torch.__version__,
        "onnxruntime": ort.__version__, "window": [T, F], "batch": 64,
    }  # fmt: skip
    shipped = sorted((ROOT / "models").glob("*.onnx"))
    result["shipped"] = {
        p.name: {"onnx_bytes": p.stat().st_size,
                 "onnxruntime_ms_per_window_1thread": round(session_ms(str(p), args.seconds / 2), 4)}
        for p in shipped
    }  # fmt: skip
    result["shipped_ms_le_0.2"] = all(
        v["onnxruntime_ms_per_window_1thread"] <= 0.2 for v in result["shipped"].values()
    )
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
    p, c, c48 = result["paper"], result["compact"], result["compact_w48"]
    assert isinstance(p, dict) and isinstance(c, dict) and isinstance(c48, dict)
    ratio = c["train_windows_per_s"] / p["train_windows_per_s"]
    result["compact_over_paper_train_throughput"] = round(ratio, 1)
    result["compact_w48_over_paper_train_throughput"] = round(
        c48["train_windows_per_s"] / p["train_windows_per_s"], 1
    )
    result["targets"] = {
        "train_ratio_ge_50": ratio >= 50,
        "compact_ms_le_0.2": c["onnxruntime_ms_per_window_1thread"] <= 0.2,
    }
    return _write(result, Path(args.out))


def _write(result: dict[str, object], out: Path) -> int:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
