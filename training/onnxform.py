"""The exported graph's convolutions in two dimensions: the same function, faster on a CPU.

    python -m training.onnxform models/NAME.onnx [...]

A network's convolutions run over time alone (``Conv`` with 3-D weights: channels, channels,
kernel). onnxruntime's CPU provider runs a 2-D convolution in its blocked channel layout (NCHWc,
with the activation fused) and a 1-D one by the general path, so ``conv2d_form`` writes each as a
2-D convolution over a height of one (weights ``(O, I, 1, k)``, stride, padding and dilation
along the width only), between an ``Unsqueeze`` and a ``Squeeze`` of that axis. A ``Relu`` after
the ``Squeeze`` moves before it, and a ``Squeeze`` read only by an ``Unsqueeze`` of the same axis
is cut with it, so the stack of convolutions stays in the blocked layout, activations fused, from
its first to its last. The
outputs agree with the 1-D graph to float32 rounding; ``benchmarks/bench_train.py`` measures the
two forms side by side (``compact_pair``).

``training.export.to_onnx`` writes every exported network in this form. The command rewrites
exported files in place (their embedded card and sidecar are kept as they are): a file already
in the form is left unchanged.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import onnx
import onnx.helper
import onnx.numpy_helper

from monitor.errors import FdiError

log = logging.getLogger(__name__)

AXIS = "fdi_conv2d_axis"  # the initializer holding the height axis (2) for Unsqueeze / Squeeze
MIN_OPSET = 13  # Unsqueeze and Squeeze take their axes as an input from opset 13


def conv2d_form(proto: onnx.ModelProto) -> int:
    """Rewrite ``proto``'s 1-D convolutions as 2-D ones over a height of one, in place; returns
    how many. Raises ``FdiError`` on a graph below opset 13."""
    opset = max((o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")), default=0)
    g = proto.graph
    inits = {i.name: i for i in g.initializer}
    convs = [
        n
        for n in g.node
        if n.op_type == "Conv" and n.input[1] in inits and len(inits[n.input[1]].dims) == 3
    ]
    if not convs:
        return 0
    if opset < MIN_OPSET:
        raise FdiError(f"conv2d form: the graph is opset {opset}, below {MIN_OPSET}")
    if AXIS not in inits:
        g.initializer.append(onnx.numpy_helper.from_array(np.array([2], dtype=np.int64), AXIS))
    rewritten = {id(n) for n in convs}
    nodes: list[onnx.NodeProto] = []
    for k, n in enumerate(g.node):
        if id(n) not in rewritten:
            nodes.append(n)
            continue
        nodes.extend(_conv2d_nodes(n, inits, g, k))
    del g.node[:]
    g.node.extend(nodes)
    _relu_before_squeeze(g)
    _cut_squeeze_unsqueeze(g)
    return len(convs)


def _conv2d_nodes(
    n: onnx.NodeProto, inits: dict[str, onnx.TensorProto], g: onnx.GraphProto, k: int
) -> list[onnx.NodeProto]:
    """``Unsqueeze -> Conv (2-D) -> Squeeze`` for the 1-D convolution ``n``."""
    w = inits[n.input[1]]
    w4 = onnx.numpy_helper.from_array(onnx.numpy_helper.to_array(w)[:, :, None, :], f"{w.name}_2d")
    g.initializer.remove(w)
    g.initializer.append(w4)
    at = {a.name: onnx.helper.get_attribute_value(a) for a in n.attribute}
    if at.get("auto_pad", b"NOTSET") not in (b"NOTSET", "NOTSET"):
        raise FdiError(f"conv2d form: {n.name or 'a Conv'} uses auto_pad, which is not rewritten")
    pads = list(at.get("pads", [0, 0]))
    kw = {
        "group": int(at.get("group", 1)),
        "kernel_shape": [1, *at.get("kernel_shape", [w.dims[2]])],
        "pads": [0, pads[0], 0, pads[1]],
        "strides": [1, *at.get("strides", [1])],
        "dilations": [1, *at.get("dilations", [1])],
    }
    base = n.name or f"conv{k}"
    x4, y4 = f"{base}_in2d", f"{base}_out2d"
    return [
        onnx.helper.make_node("Unsqueeze", [n.input[0], AXIS], [x4], name=f"{base}_unsqueeze"),
        onnx.helper.make_node("Conv", [x4, w4.name, *n.input[2:]], [y4], name=f"{base}_2d", **kw),
        onnx.helper.make_node("Squeeze", [y4, AXIS], [n.output[0]], name=f"{base}_squeeze"),
    ]


def _readers(g: onnx.GraphProto) -> dict[str, list[onnx.NodeProto]]:
    readers: dict[str, list[onnx.NodeProto]] = {}
    for n in g.node:
        for i in n.input:
            readers.setdefault(i, []).append(n)
    return readers


def _relu_before_squeeze(g: onnx.GraphProto) -> None:
    """``Squeeze -> Relu`` over the height axis, the Relu the Squeeze's only reader, to ``Relu ->
    Squeeze``: the Relu on the 4-D tensor, where onnxruntime fuses it into the convolution."""
    readers, outputs = _readers(g), {o.name for o in g.output}
    nodes = list(g.node)
    at = {id(n): k for k, n in enumerate(nodes)}
    for s in nodes:
        if s.op_type != "Squeeze" or s.input[1:] != [AXIS] or s.output[0] in outputs:
            continue
        rs = readers.get(s.output[0], [])
        if len(rs) != 1 or rs[0].op_type != "Relu":
            continue
        r = rs[0]
        x4, out = s.input[0], r.output[0]
        r.input[:] = [x4]
        r.output[:] = [f"{out}_2d"]
        s.input[:] = [f"{out}_2d", AXIS]
        s.output[:] = [out]
        a, b = at[id(s)], at[id(r)]  # the Relu takes the Squeeze's place, and the Squeeze its
        nodes[a], nodes[b] = r, s
        at[id(r)], at[id(s)] = a, b
    del g.node[:]
    g.node.extend(nodes)


def _cut_squeeze_unsqueeze(g: onnx.GraphProto) -> None:
    """``Squeeze -> Unsqueeze`` over the height axis, the Unsqueeze the Squeeze's only reader:
    both cut, the Unsqueeze's readers reading the 4-D tensor."""
    producer = {o: n for n in g.node for o in n.output}
    readers, outputs = _readers(g), {o.name for o in g.output}
    cut: set[int] = set()
    for u in g.node:
        if u.op_type != "Unsqueeze" or u.input[1:] != [AXIS] or u.output[0] in outputs:
            continue
        s = producer.get(u.input[0])
        if s is None or s.op_type != "Squeeze" or s.input[1:] != [AXIS]:
            continue
        if len(readers[s.output[0]]) != 1 or s.output[0] in outputs:
            continue
        for reader in readers.get(u.output[0], []):
            reader.input[:] = [s.input[0] if i == u.output[0] else i for i in reader.input]
        cut.update((id(s), id(u)))
    kept = [n for n in g.node if id(n) not in cut]
    del g.node[:]
    g.node.extend(kept)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m training.onnxform", description=__doc__)
    parser.add_argument("models", nargs="+", type=Path, help="exported models/NAME.onnx")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for p in args.models:
        proto = onnx.load(str(p))
        n = conv2d_form(proto)
        if n:
            onnx.checker.check_model(proto)
            onnx.save(proto, str(p))
        log.info("%s: %d convolutions rewritten", p, n)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
