"""ONNX Runtime's ``DeformConv`` replaced by compiled sampling and its own matrix product.

ORT's CPU ``DeformConv`` was 44 % of the shipped keypoint network's time at 376×240 (two
128 → 128 3×3 layers at 1/8 resolution: 17 of 38 ms on one thread). A deformable
convolution is a bilinear gather of the input at the offset taps (im2col) followed by
one matrix product with the weights. Here the gather is a numba kernel (a position's 9
taps × all channels, reading the input channel-last so that each corner is one
contiguous row), and the product stays in ORT: each ``DeformConv`` node becomes
``columns · W + B → Transpose → Reshape`` fed by the columns as a new graph input, and the graph
is cut there into stages, ORT sessions run one after the other with the columns computed
between them. Outputs agree with ORT's own operator to float rounding.

Only the form our networks export is replaced: 2-D, stride 1, dilation 1, one group and
one offset group, no mask. A graph with any other ``DeformConv`` runs as it is.
"""

import threading
from dataclasses import dataclass

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True, fastmath=True)
def deform_columns(
    x: np.ndarray, offset: np.ndarray, h: int, w: int, kh: int, kw: int, pad_h: int,
    pad_w: int, cols: np.ndarray,
) -> None:  # fmt: skip
    """The im2col of a deformable convolution into ``cols (oh·ow, kh·kw·C)``: input
    ``x (h·w, C)`` (channel-last), ``offset (2·kh·kw, oh, ow)`` ((dy, dx) per tap);
    bilinear samples, zero outside the input, column tap·C + channel, for stride 1 and
    dilation 1. Every element of ``cols`` is written (it may be a reused buffer)."""
    c_in = x.shape[1]
    oh, ow = offset.shape[1], offset.shape[2]
    taps = kh * kw
    for i in range(oh):
        for j in range(ow):
            p = i * ow + j
            for k in range(taps):
                base = k * c_in
                for c in range(c_in):
                    cols[p, base + c] = 0.0
                y = i - pad_h + k // kw + offset[2 * k, i, j]
                xx = j - pad_w + k % kw + offset[2 * k + 1, i, j]
                if y <= -1.0 or y >= h or xx <= -1.0 or xx >= w:
                    continue
                y0, x0 = int(np.floor(y)), int(np.floor(xx))
                fy, fx = y - y0, xx - x0
                for dy in range(2):
                    row = y0 + dy
                    if row < 0 or row >= h:
                        continue
                    wy = fy if dy else 1.0 - fy
                    for dx in range(2):
                        col = x0 + dx
                        if col < 0 or col >= w:
                            continue
                        weight = np.float32(wy * (fx if dx else 1.0 - fx))
                        q = row * w + col
                        for c in range(c_in):
                            cols[p, base + c] += weight * x[q, c]


@dataclass(frozen=True)
class _Cut:
    """One replaced ``DeformConv``: its input and offset tensors, kernel and padding, and
    the names of the new inputs the next stage reads (the columns, the output shape)."""

    x: str
    offset: str
    kernel: tuple[int, int]
    pads: tuple[int, int]
    out_channels: int
    columns: str
    shape: str


def _attrs(node) -> dict:
    from onnx import helper

    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def _replaceable(node, weights: dict) -> bool:
    a = _attrs(node)
    pads = list(a.get("pads", [0, 0, 0, 0]))
    w = weights.get(node.input[1])
    return (
        node.op_type == "DeformConv"
        and node.domain in ("", "ai.onnx")
        and len(node.input) in (3, 4)  # no mask
        and (len(node.input) == 3 or node.input[3] in weights or node.input[3] == "")
        and w is not None
        and w.ndim == 4
        and list(a.get("strides", [1, 1])) == [1, 1]
        and list(a.get("dilations", [1, 1])) == [1, 1]
        and a.get("group", 1) == 1
        and a.get("offset_group", 1) == 1
        and pads[:2] == pads[2:]  # the same padding at both ends
    )


def _gather(ends: list[str], available: set[str], produced_by: dict, skip: set[str]):
    """The nodes that compute ``ends`` from ``available`` tensors (and constants in
    ``skip``), and which of ``available`` they read."""
    members, inputs, seen = {}, [], set()
    stack = list(ends)
    while stack:
        t = stack.pop()
        if t in seen or t in skip or t == "":
            continue
        seen.add(t)
        if t in available:
            inputs.append(t)
            continue
        node = produced_by[t]
        members[id(node)] = node
        stack.extend(node.input)
    return members, inputs


def _replacement(n, k: int, weights: dict) -> tuple[_Cut, list, list]:
    """The cut for DeformConv node ``n`` (the k-th), its MatMul → Add → Transpose →
    Reshape nodes and their constants: W as (kh·kw·c, o), row tap·c + channel, and the
    bias as (1, o). (columns · W and a transpose: 10 % faster in ORT than a Gemm of
    W · columnsᵀ.)"""
    from onnx import helper, numpy_helper

    W = weights[n.input[1]]
    o, c, kh, kw = W.shape
    pads = _attrs(n).get("pads", [0, 0, 0, 0])
    p = f"_deform{k}_"
    cut = _Cut(n.input[0], n.input[2], (kh, kw), (pads[0], pads[1]), o, p + "columns", p + "shape")
    w2 = np.ascontiguousarray(W.transpose(2, 3, 1, 0).reshape(kh * kw * c, o), np.float32)
    bias = weights.get(n.input[3]) if len(n.input) == 4 and n.input[3] else None
    b2 = np.zeros((1, o), np.float32) if bias is None else bias.reshape(1, o)
    constants = [numpy_helper.from_array(w2, p + "w"),
                 numpy_helper.from_array(b2.astype(np.float32), p + "b")]  # fmt: skip
    nodes = [helper.make_node("MatMul", [cut.columns, p + "w"], [p + "product"]),
             helper.make_node("Add", [p + "product", p + "b"], [p + "biased"]),
             helper.make_node("Transpose", [p + "biased"], [p + "flat"], perm=[1, 0]),
             helper.make_node("Reshape", [p + "flat", cut.shape], [n.output[0]])]  # fmt: skip
    return cut, nodes, constants


def split_deform_convs(model) -> tuple[list, list[_Cut]]:
    """The stages (ONNX models, in order) and the cuts between them; ``([], [])`` when
    the graph has no replaceable ``DeformConv`` (or one that is not)."""
    import onnx
    from onnx import helper, numpy_helper

    graph = model.graph
    weights = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    deform = [n for n in graph.node if n.op_type == "DeformConv"]
    if not deform or not all(_replaceable(n, weights) for n in deform):
        return [], []
    cuts: list[_Cut] = []
    nodes, constants = [], list(graph.initializer)
    for n in graph.node:
        if n.op_type != "DeformConv":
            nodes.append(n)
            continue
        cut, replacement, extra = _replacement(n, len(cuts), weights)
        cuts.append(cut)
        nodes += replacement
        constants += extra
    order = {id(n): i for i, n in enumerate(nodes)}
    produced_by = {t: n for n in nodes for t in n.output}
    skip = {c.name for c in constants}
    declared = {v.name: v for v in list(graph.input) + list(graph.output)}

    shapes = {c.shape for c in cuts}

    def info(name: str) -> "onnx.ValueInfoProto":
        kind = onnx.TensorProto.INT64 if name in shapes else onnx.TensorProto.FLOAT
        return declared.get(name) or helper.make_tensor_value_info(name, kind, None)

    # stage s runs from the graph's inputs (s = 0) or cut s−1's new inputs to cut s's
    # input and offset (the last: to the graph's outputs), reading what earlier stages made
    stages, made = [], {i.name for i in graph.input if i.name not in skip}
    for s in range(len(cuts) + 1):
        if s:
            made |= {cuts[s - 1].columns, cuts[s - 1].shape}
        ends = [o.name for o in graph.output] if s == len(cuts) else [cuts[s].x, cuts[s].offset]
        members, inputs = _gather(ends, made, produced_by, skip)
        body = sorted(members.values(), key=lambda n: order[id(n)])
        used = {i for n in body for i in n.input}
        sub = helper.make_graph(body, f"stage{s}", [info(t) for t in inputs],
                                [info(t) for t in ends],
                                [c for c in constants if c.name in used])  # fmt: skip
        stages.append(helper.make_model(sub, opset_imports=model.opset_import,
                                        ir_version=model.ir_version))  # fmt: skip
        made |= {t for n in body for t in n.output}
    return stages, cuts


class StagedNetwork:
    """Sessions run in order, the deformable columns computed between them; called as an
    ORT session is (``run(output_names, feed)``), one image at a time."""

    def __init__(self, stages: list, cuts: list[_Cut], make_session) -> None:
        self.sessions = [make_session(m.SerializeToString()) for m in stages]
        self.inputs = [[i.name for i in s.get_inputs()] for s in self.sessions]
        self.produces = [[o.name for o in s.get_outputs()] for s in self.sessions]
        self.cuts = cuts
        self.outputs = self.produces[-1]
        self._local = threading.local()

    def _buffer(self, cut: int, shape: tuple[int, int]) -> np.ndarray:
        """This thread's columns buffer of a cut, kept between calls: a fresh 6 MB array a
        call cost as much as the sampling itself (the pages are faulted in and zeroed
        each time). The two images of a stereo pair run on two threads."""
        if not hasattr(self._local, "buffers"):
            self._local.buffers = {}
        buffers = self._local.buffers
        if cut not in buffers or buffers[cut].shape != shape:
            buffers[cut] = np.empty(shape, np.float32)
        return buffers[cut]

    def run(self, names: list[str], feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        if next(iter(feed.values())).shape[0] != 1:
            raise ValueError("the staged network takes one image at a time")
        env = dict(feed)
        for s, session in enumerate(self.sessions):
            out = session.run(self.produces[s], {k: env[k] for k in self.inputs[s]})
            env.update(zip(self.produces[s], out, strict=True))
            if s < len(self.cuts):
                cut = self.cuts[s]
                x, offset = env[cut.x], env[cut.offset]
                _, c, h, w = x.shape
                channel_last = np.ascontiguousarray(x[0].reshape(c, h * w).T)
                oh, ow = offset.shape[2:]
                cols = self._buffer(s, (oh * ow, cut.kernel[0] * cut.kernel[1] * c))
                deform_columns(channel_last, np.ascontiguousarray(offset[0]), h, w,
                               *cut.kernel, *cut.pads, cols)  # fmt: skip
                env[cut.columns] = cols
                env[cut.shape] = np.array([1, cut.out_channels, oh, ow], np.int64)
        return [env[o] for o in names]
