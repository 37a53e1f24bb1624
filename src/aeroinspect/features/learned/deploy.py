"""ONNX export of a keypoint network and its ONNX Runtime twin, which the extractor and
the ``learned`` front end use like the PyTorch module (the deformable convolutions export
to ONNX's DeformConv, opset 19; any input size, multiples of 8).

ONNX Runtime's CPU ``Elu`` computes one element at a time (about 3 ns each, a third of the
shipped network's time at 376×240); :func:`vectorised_elu` rewrites every ``Elu`` with
0 < α ≤ 1 into the same function of vectorised operators, ``max(x, α·(exp(min(x, 0)) − 1))``
(for x ≤ 0, α(eˣ − 1) ≥ x; for x > 0 it is 0 < x), before the session is built. The
outputs agree to float rounding (≤ 3e-6 on the shipped network)."""

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from aeroinspect.errors import InputError

if TYPE_CHECKING:
    import onnx

    from aeroinspect.features.learned.model import LightKeypointNet


def export_onnx(model: nn.Module, path: Path, size: tuple[int, int] = (240, 320)) -> Path:
    """Write ``model`` (``(B, 1, H, W)`` → semi[, desc]) to ``path``; height and width are
    dynamic, ``size`` (H, W) is only the trace's."""
    x = torch.rand(1, 1, *size, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        out = model.eval()(x)
    names = ["semi", "desc"] if isinstance(out, tuple) else ["semi"]
    h, w = torch.export.Dim("h8", min=2, max=512), torch.export.Dim("w8", min=2, max=512)
    torch.onnx.export(model, (x,), str(path), input_names=["image"], output_names=names,
                      opset_version=19, dynamo=True, external_data=False, verbose=False,
                      dynamic_shapes={"x": {2: 8 * h, 3: 8 * w}})  # fmt: skip
    return path


def vectorised_elu(model: "onnx.ModelProto") -> int:
    """Replace, in place, each ``Elu`` node of ``model``'s graph with 0 < α ≤ 1 by
    Min → Exp → Sub (→ Mul) → Max; returns how many were replaced."""
    import onnx
    from onnx import helper, numpy_helper

    graph = model.graph
    nodes: list[onnx.NodeProto] = []
    constants: dict[float, str] = {}  # value → the name of its scalar initializer

    def constant(value: float) -> str:
        return constants.setdefault(value, f"_elu_const_{len(constants)}")

    count = 0
    for i, node in enumerate(graph.node):
        alpha = next((a.f for a in node.attribute if a.name == "alpha"), 1.0)
        if node.op_type != "Elu" or node.domain not in ("", "ai.onnx") or not 0 < alpha <= 1:
            nodes.append(node)
            continue
        x, y, p = node.input[0], node.output[0], f"_elu{i}_"
        nodes += [
            helper.make_node("Min", [x, constant(0.0)], [p + "neg"]),
            helper.make_node("Exp", [p + "neg"], [p + "exp"]),
            helper.make_node("Sub", [p + "exp", constant(1.0)], [p + "em1"]),
        ]
        tail = p + "em1"
        if alpha != 1:
            nodes.append(helper.make_node("Mul", [tail, constant(alpha)], [p + "scaled"]))
            tail = p + "scaled"
        nodes.append(helper.make_node("Max", [x, tail], [y]))
        count += 1
    del graph.node[:]
    graph.node.extend(nodes)
    graph.initializer.extend(
        numpy_helper.from_array(np.array(v, np.float32), k) for v, k in constants.items()
    )
    return count


class OnnxKeypointNet:
    """An exported network in ONNX Runtime, called like the module: a ``(1, 1, H, W)``
    float tensor in [0, 1] → ``(semi, desc)`` tensors (``semi`` alone for a detector).
    ``staged``: its deformable convolutions as compiled sampling plus ORT's matrix
    product (:mod:`aeroinspect.features.learned.staged`); off: ORT's own operator."""

    def __init__(self, path: Path, threads: int = 2, staged: bool = True) -> None:
        import onnxruntime as ort

        if not path.is_file():
            raise InputError(f"{path}: no such ONNX model")
        import onnx

        from aeroinspect.features.learned.staged import StagedNetwork, split_deform_convs

        opts = ort.SessionOptions()
        opts.intra_op_num_threads, opts.inter_op_num_threads = threads, 1

        def session(data: bytes) -> "ort.InferenceSession":
            return ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])

        try:
            model = onnx.load(str(path))
            vectorised_elu(model)
            stages, cuts = split_deform_convs(model) if staged else ([], [])
            if stages:
                self.network = StagedNetwork(stages, cuts, session)
            else:
                self.network = session(model.SerializeToString())
        except Exception as exc:  # onnx and ORT raise their own untyped errors for a bad file
            raise InputError(f"{path}: not an ONNX model ({exc})") from None
        self.staged = bool(stages)
        self.outputs = (
            self.network.outputs if stages else [o.name for o in self.network.get_outputs()]
        )

    def eval(self) -> "OnnxKeypointNet":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...] | torch.Tensor:
        feed = {"image": np.ascontiguousarray(x.numpy(), dtype=np.float32)}
        out = [torch.from_numpy(a) for a in self.network.run(self.outputs, feed)]
        return tuple(out) if len(out) > 1 else out[0]


def open_network(path: Path, threads: int = 2) -> OnnxKeypointNet:
    """A keypoint network in ONNX Runtime from an ``.onnx`` file, or from a ``keypoints
    train`` checkpoint exported to a temporary file first (a few seconds)."""
    from aeroinspect.features.learned.train import load_keypoint_model

    if path.suffix == ".onnx":
        return OnnxKeypointNet(path, threads)
    model = load_keypoint_model(path)
    with tempfile.TemporaryDirectory() as tmp:
        return OnnxKeypointNet(export_onnx(model, Path(tmp) / "keypoints.onnx"), threads)


def network_from_onnx(path: Path) -> "LightKeypointNet":
    """The :class:`~aeroinspect.features.learned.model.LightKeypointNet` an ``.onnx`` file
    of :func:`export_onnx` was exported from, back in PyTorch (eval mode): its shape and
    activation read from the graph, its weights from the initializers. The export folds
    each batch norm that follows a convolution into it (weight scaled, ``NAME_bias``
    added); here the folded weight goes back into the convolution and its batch norm
    becomes the identity plus that bias, so the module computes what the file does (to
    float rounding). A file of another network is an :class:`InputError`."""
    import onnx
    from onnx import numpy_helper

    from aeroinspect.features.learned.model import LightConfig, LightKeypointNet

    if not path.is_file():
        raise InputError(f"{path}: no such ONNX model")
    try:
        graph = onnx.load(str(path)).graph
    except Exception as exc:  # onnx raises its own untyped errors for a bad file
        raise InputError(f"{path}: not an ONNX model ({exc})") from None
    weights = {i.name: torch.from_numpy(numpy_helper.to_array(i).copy()) for i in graph.initializer}
    ops = {n.op_type for n in graph.node}
    try:
        deform = sorted({int(k.split(".")[1]) for k in weights if k.endswith(".offset.0.weight")})
        widths = tuple(
            int(weights[f"encoder.{k}.weight"].shape[0]) for k in ("0", "3", "7.3", "9.3")
        )
        config = LightConfig(
            widths=widths,
            deformable=len(deform),
            head=int(weights["detector.0.3.weight"].shape[0]),
            descriptor=int(weights["descriptor.1.weight"].shape[0]),
            activation="relu" if "Relu" in ops and "Elu" not in ops else "elu",
        )
    except (KeyError, IndexError, ValueError) as exc:
        raise InputError(f"{path}: not an exported keypoint network ({exc})") from None
    model = LightKeypointNet(config).eval()
    state = model.state_dict()
    loaded: dict[str, torch.Tensor] = {}
    for name, param in state.items():
        if name in weights:
            loaded[name] = weights[name]
            continue
        # a folded batch norm: the module before it in the same Sequential holds the bias
        prefix, _, field = name.rpartition(".")
        parent, _, index = prefix.rpartition(".")
        conv = f"{parent}.{int(index) - 1}.weight" if index.isdigit() else None
        if conv is None or f"{conv}_bias" not in weights:
            if field == "num_batches_tracked":
                loaded[name] = param
                continue
            raise InputError(f"{path}: not an exported keypoint network (no {name})")
        eps = model.get_submodule(prefix).eps  # var = 1 − eps: the identity
        loaded[name] = {
            "weight": torch.ones_like(param),
            "bias": weights[f"{conv}_bias"],
            "running_mean": torch.zeros_like(param),
            "running_var": torch.full_like(param, 1 - eps),
            "num_batches_tracked": param,
        }[field]
    try:
        model.load_state_dict(loaded)
    except RuntimeError as exc:
        raise InputError(f"{path}: not an exported keypoint network ({exc})") from None
    return model
