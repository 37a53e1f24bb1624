"""ONNX export of a keypoint network and its ONNX Runtime twin, which the extractor and
the ``learned`` front end use like the PyTorch module (the deformable convolutions export
to ONNX's DeformConv, opset 19; any input size, multiples of 8)."""

import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

from aeroinspect.errors import InputError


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


class OnnxKeypointNet:
    """An exported network in ONNX Runtime, called like the module: a ``(1, 1, H, W)``
    float tensor in [0, 1] → ``(semi, desc)`` tensors (``semi`` alone for a detector)."""

    def __init__(self, path: Path, threads: int = 2) -> None:
        import onnxruntime as ort

        if not path.is_file():
            raise InputError(f"{path}: no such ONNX model")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads, opts.inter_op_num_threads = threads, 1
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # ORT raises its own untyped errors for a bad file
            raise InputError(f"{path}: not an ONNX model ({exc})") from None
        self.outputs = [o.name for o in self.session.get_outputs()]

    def eval(self) -> "OnnxKeypointNet":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...] | torch.Tensor:
        feed = {"image": np.ascontiguousarray(x.numpy(), dtype=np.float32)}
        out = [torch.from_numpy(a) for a in self.session.run(self.outputs, feed)]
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
