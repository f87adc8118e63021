"""Int8 weight storage for an exported ONNX model (`shadowmap export --weights int8`).

The large matrices of a linear layer (MatMul or Gemm weights) are stored as int8
with one float32 scale per output column (symmetric, round to nearest), and
turned back into float32 by a ``Cast`` and a ``Mul`` whose inputs are all
initializers. ONNX Runtime folds those two nodes into a constant when it loads
the file, so inference runs the same float graph at the same speed; only the
file shrinks (a three-member joint head: 9.2 MB of float32 matrices become
2.3 MB). The dequantized values are exact float32 products, so PyTorch can be
given the very same weights (`float_initializers`, used by `train --init`).
"""

from __future__ import annotations

import numpy as np

QUANTIZED = "_int8"  # suffix of the int8 initializer that replaces a float one
SCALE = "_scale"  # suffix of its per-column float32 scale
MIN_ELEMENTS = 65536  # smaller tensors stay float32: they hardly change the size


def _reduced_axis(node, index: int) -> int | None:
    """The input-feature axis of weight input ``index`` of ``node``, or None when the
    tensor is not a linear layer's weight there (then it is left as it is)."""
    if index != 1:
        return None
    if node.op_type == "MatMul":
        return -2  # (..., K, N): one scale per leading index and output column
    if node.op_type == "Gemm":
        trans_b = next((a.i for a in node.attribute if a.name == "transB"), 0)
        return 1 if trans_b else 0
    return None


def quantize_weights(model, min_elements: int = MIN_ELEMENTS) -> list[str]:
    """Store ``model``'s large linear-layer weights as int8, in place; the names done.

    Each weight keeps its name as the output of its dequantizing ``Mul``, so the
    nodes that read it are untouched."""
    from onnx import TensorProto, helper, numpy_helper

    graph = model.graph
    uses: dict[str, list[tuple[object, int]]] = {}
    for node in graph.node:
        for i, name in enumerate(node.input):
            uses.setdefault(name, []).append((node, i))
    done, dequantize = [], []
    for init in list(graph.initializer):
        if init.data_type != TensorProto.FLOAT or np.prod(init.dims) < min_elements:
            continue
        axes = {_reduced_axis(node, i) for node, i in uses.get(init.name, [])}
        if not axes or None in axes or len(axes) != 1:
            continue
        (axis,) = axes
        w = numpy_helper.to_array(init).astype(np.float32)
        scale = np.abs(w).max(axis=axis, keepdims=True) / 127.0
        scale = np.where(scale > 0, scale, 1.0).astype(np.float32)
        q = np.clip(np.rint(w / scale), -127, 127).astype(np.int8)
        name = init.name
        graph.initializer.remove(init)
        graph.initializer.extend(
            [
                numpy_helper.from_array(q, name + QUANTIZED),
                numpy_helper.from_array(scale, name + SCALE),
            ]
        )
        as_float = name + QUANTIZED + "_float"
        dequantize += [
            helper.make_node("Cast", [name + QUANTIZED], [as_float], to=TensorProto.FLOAT),
            helper.make_node("Mul", [as_float, name + SCALE], [name]),
        ]
        done.append(name)
    for node in reversed(dequantize):  # first in the graph: their inputs are initializers
        graph.node.insert(0, node)
    return done


def quantize_file(path) -> list[str]:
    """`quantize_weights` on the ONNX file at ``path``, checked and written back."""
    import onnx

    model = onnx.load(str(path))
    done = quantize_weights(model)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return done


def float_initializers(model) -> dict[str, np.ndarray]:
    """Every float weight of ``model`` by the name its nodes read it under: float
    initializers as stored, int8 ones (`quantize_weights`) dequantized exactly as
    ONNX Runtime computes them."""
    from onnx import numpy_helper

    stored = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    out = {k: v for k, v in stored.items() if v.dtype != np.int8}
    casts = {n.output[0]: n.input[0] for n in model.graph.node if n.op_type == "Cast"}
    for node in model.graph.node:
        if node.op_type != "Mul" or len(node.input) != 2:
            continue
        q = stored.get(casts.get(node.input[0], ""))
        scale = stored.get(node.input[1])
        if q is not None and q.dtype == np.int8 and scale is not None:
            out[node.output[0]] = q.astype(np.float32) * scale.astype(np.float32)
    return out
