"""The exported graph's convolutions in two dimensions (``training.onnxform``): the same outputs
as the 1-D graph, the stack of convolutions left in 4-D, the shipped files in that form, and a
file rewritten in place keeps its card."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnx.helper
import onnx.numpy_helper
import onnxruntime as ort
import pytest
import torch

from monitor.errors import FdiError
from monitor.model.infer import read_metadata
from training.export import to_onnx
from training.model import build_model, model_args
from training.onnx_meta import save_onnx
from training.onnxform import AXIS, conv2d_form, main

ROOT = Path(__file__).resolve().parents[2]
ROTORS = list(range(12, 18))


def _outputs(proto: onnx.ModelProto, x: np.ndarray) -> list[np.ndarray]:
    sess = ort.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    return sess.run(["mean", "log_var"], {"x": x})  # type: ignore[return-value]


def _conv_weight_ranks(proto: onnx.ModelProto) -> list[int]:
    inits = {i.name: len(i.dims) for i in proto.graph.initializer}
    return [inits[n.input[1]] for n in proto.graph.node if n.op_type == "Conv"]


def _network(members: int) -> torch.nn.Module:
    torch.manual_seed(3)
    member = {"arch": "compact", "args": model_args("compact", 100, 18, 6, ROTORS)}
    model = (
        build_model("ensemble", {"members": [member] * members})
        if members > 1
        else build_model("compact", member["args"])
    )
    with torch.no_grad():  # batch norm statistics that are not the identity
        model.train()
        for _ in range(3):
            model(torch.randn(32, 100, 18) * 2.0 + 0.5)
    return model.eval()


@pytest.mark.parametrize("members", [1, 3], ids=["compact", "ensemble-of-3"])
def test_conv2d_form_gives_the_1d_graphs_outputs(members: int) -> None:
    model = _network(members)
    flat, formed = to_onnx(model, 100, 18, conv2d=False), to_onnx(model, 100, 18)
    assert set(_conv_weight_ranks(flat)) == {3}
    assert set(_conv_weight_ranks(formed)) == {4}
    # the stack stays 4-D: one Unsqueeze into it, one Squeeze out of it, every Relu inside it
    axis_ops = [n.op_type for n in formed.graph.node if AXIS in n.input]
    assert axis_ops == ["Unsqueeze", "Squeeze"], axis_ops
    order = [n.op_type for n in formed.graph.node]
    stack = order[order.index("Unsqueeze") : len(order) - order[::-1].index("Squeeze")]
    assert stack == ["Unsqueeze", "Conv", "Relu", "Conv", "Relu", "Conv", "Relu", "Squeeze"]
    x = np.random.default_rng(4).normal(size=(50, 100, 18)).astype(np.float32)
    for a, b in zip(_outputs(flat, x), _outputs(formed, x), strict=True):
        np.testing.assert_allclose(b, a, atol=1e-5, rtol=0)
    assert conv2d_form(formed) == 0  # a graph in the form is left as it is


def test_shipped_models_are_in_the_form() -> None:
    shipped = sorted((ROOT / "models").glob("**/*.onnx"))
    assert shipped
    for p in shipped:
        ranks = _conv_weight_ranks(onnx.load(str(p)))
        assert ranks and set(ranks) == {4}, (p.name, ranks)


def test_rewriting_a_file_keeps_its_card(tmp_path: Path) -> None:
    flat = to_onnx(_network(1), 100, 18, conv2d=False)  # a file exported without the pass
    p = save_onnx(flat, read_metadata(ROOT / "models" / "hexa-x-rpm.onnx"), tmp_path / "m.onnx")
    before = read_metadata(p)
    x = np.random.default_rng(5).normal(size=(9, 100, 18)).astype(np.float32)
    want = _outputs(flat, x)
    assert main([str(p)]) == 0
    got = onnx.load(str(p))
    assert set(_conv_weight_ranks(got)) == {4}
    assert read_metadata(p) == before
    for a, b in zip(want, _outputs(got, x), strict=True):
        np.testing.assert_allclose(b, a, atol=1e-5, rtol=0)


def test_a_graph_below_opset_13_is_refused() -> None:
    w = onnx.numpy_helper.from_array(np.ones((2, 3, 5), np.float32), "w")
    node = onnx.helper.make_node("Conv", ["x", "w"], ["y"], kernel_shape=[5], pads=[2, 2])
    graph = onnx.helper.make_graph(
        [node],
        "g",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1, 3, 10])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1, 2, 10])],
        [w],
    )
    proto = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 11)])
    with pytest.raises(FdiError, match="opset 11"):
        conv2d_form(proto)
