"""A tiny valid model for tests (no torch): window mean of each rotor channel, relative to the
mean of all rotors, times a gain. Gives a plausible severity on real data, and lets the daemon and
``monitor.model.infer`` be tested without training anything.

``severity_r = gain * (z_r - mean_j z_j) + bias`` where ``z`` is the normalised window mean of the
rotor channels; ``log_var`` is a constant, so the interval has a fixed half width.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from monitor.model.infer import ModelMeta
from training.onnx_meta import save_onnx

BASE = ("pn", "pe", "pd", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r")


def tiny_meta(
    frame: str = "hexa-x",
    rotor_count: int = 6,
    rotor_channel: str = "rpm",
    rate_hz: float = 10.0,
    window: int = 100,
    rotor_offset: float | None = None,
    rotor_scale: float | None = None,
    name: str = "tiny-test",
    response_slope: float = 0.0,
    after_in_flight_baseline: bool = False,
) -> ModelMeta:
    names = BASE + tuple(f"rotor{i + 1}" for i in range(rotor_count))
    r_off = (
        rotor_offset if rotor_offset is not None else (5000.0 if rotor_channel == "rpm" else 1500.0)
    )
    r_scale = (
        rotor_scale
        if rotor_scale is not None
        else (r_off * 0.2 if rotor_channel == "rpm" else 100.0)
    )
    offset = [0.0] * len(BASE) + [r_off] * rotor_count
    scale = [1.0] * len(BASE) + [r_scale] * rotor_count
    return ModelMeta(
        name=name,
        frame=frame,
        rotor_count=rotor_count,
        rotor_channel=rotor_channel,
        rate_hz=rate_hz,
        window=window,
        feature_names=names,
        norm_offset=tuple(offset),
        norm_scale=tuple(scale),
        version="test",
        arch="tiny-linear",
        response_slope=response_slope,
        training={"config": {"calibrate_flights": True}} if after_in_flight_baseline else {},
    )


def tiny_onnx(
    n_features: int,
    rotor_index: Sequence[int],
    gain: float = 1.0,
    bias: float = 0.0,
    log_var: float = -9.0,
) -> onnx.ModelProto:
    """Graph: x (B,T,F) -> ReduceMean over T -> MatMul W (F,R) + b -> mean; constant log_var."""
    r = len(rotor_index)
    w = np.zeros((n_features, r), dtype=np.float32)
    for j, col in enumerate(rotor_index):
        for col2 in rotor_index:
            w[col2, j] -= gain / r
        w[col, j] += gain
    b = np.full((r,), bias, dtype=np.float32)
    wv = np.zeros((n_features, r), dtype=np.float32)
    bv = np.full((r,), log_var, dtype=np.float32)
    nodes = [
        helper.make_node("ReduceMean", ["x"], ["m"], axes=[1], keepdims=0),
        helper.make_node("MatMul", ["m", "W"], ["mw"]),
        helper.make_node("Add", ["mw", "b"], ["mean"]),
        helper.make_node("MatMul", ["m", "Wv"], ["mv"]),
        helper.make_node("Add", ["mv", "bv"], ["log_var"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", "time", n_features])],
        [
            helper.make_tensor_value_info("mean", TensorProto.FLOAT, ["batch", r]),
            helper.make_tensor_value_info("log_var", TensorProto.FLOAT, ["batch", r]),
        ],
        initializer=[
            numpy_helper.from_array(w, "W"),
            numpy_helper.from_array(b, "b"),
            numpy_helper.from_array(wv, "Wv"),
            numpy_helper.from_array(bv, "bv"),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model


def make_test_model(
    path: str | Path,
    frame: str = "hexa-x",
    rotor_count: int = 6,
    rotor_channel: str = "rpm",
    rate_hz: float = 10.0,
    window: int = 100,
    gain: float = 1.0,
    bias: float = 0.0,
    **meta_kwargs: float | str | None,
) -> Path:
    """Write a tiny valid model (``path`` + sidecar JSON) and return ``path``.

    With the default normalisation (rpm: offset 5000, scale 1000), a rotor spinning 1 % faster
    than the mean of all rotors reads about ``gain * 0.05`` severity."""
    meta = tiny_meta(frame, rotor_count, rotor_channel, rate_hz, window, **meta_kwargs)  # type: ignore[arg-type]
    proto = tiny_onnx(len(meta.feature_names), meta.rotor_index, gain=gain, bias=bias)
    return save_onnx(proto, meta, path)
