"""Deployment: ONNX export checked against PyTorch, ONNX Runtime inference, and the
numbers users compare detectors by (parameters, size, GFLOPs, FPS)."""

import json
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import onnx
import onnxruntime as ort
import torch
from torch import nn

from aeroinspect.detect.data import letterbox
from aeroinspect.detect.evaluate import postprocess
from aeroinspect.detect.loss import decode
from aeroinspect.detect.model import AMCD, parameter_count
from aeroinspect.errors import InputError


class Decoded(nn.Module):
    """AMCD with decoding: ``(B, 3, S, S)`` → ``(B, N, 5 + C)`` boxes, objectness, class
    probabilities (NMS stays outside the graph)."""

    def __init__(self, model: AMCD) -> None:
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return decode(self.model(x), self.model.config)


def export_onnx(model: AMCD, path: Path, check: bool = True) -> float:
    """Write ``path`` (opset 18, the torch.export-based exporter, batch 1; the class names
    and input size in its metadata) and return the largest difference between ONNX
    Runtime and PyTorch on a random input, checked ≤ 1e-4 when ``check``: absolute for the
    scores; for the box corners (pixels) relative to the input size, or to the corner
    itself where it lies farther out (relative to the corner alone would be meaningless
    near 0, where a corner is the difference of a centre and a half-size of hundreds of
    pixels; a far-out corner comes from an unbounded exp(t) of the size and is only as
    exact as float32 is at its magnitude)."""
    model = model.eval()
    size = model.config.input_size
    x = torch.rand(1, 3, size, size, generator=torch.Generator().manual_seed(0))
    wrapped = Decoded(model).eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(wrapped, (x,), str(path), input_names=["images"], output_names=["detections"],
                      opset_version=18, dynamo=True, external_data=False,
                      verbose=False)  # fmt: skip
    proto = onnx.load(str(path))
    for key, value in (("names", json.dumps(list(model.config.names))), ("input_size", str(size))):
        proto.metadata_props.add(key=key, value=value)
    onnx.save(proto, str(path))
    with torch.no_grad():
        ref = wrapped(x).numpy()
    got = session(path).run(None, {"images": x.numpy()})[0]
    scale = np.ones_like(ref)
    scale[..., :4] = np.maximum(size, np.abs(ref[..., :4]))  # corners, in pixels
    diff = float((np.abs(got - ref) / scale).max())
    if check and diff > 1e-4:
        raise InputError(f"{path}: ONNX Runtime differs from PyTorch by {diff:.2e} (> 1e-4)")
    return diff


def session(path: Path, threads: int = 2) -> ort.InferenceSession:
    if not path.is_file():
        raise InputError(f"{path}: no such ONNX file")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # ONNX Runtime's errors (InvalidProtobuf, Fail, …) share no base
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: ONNX Runtime cannot load it ({reason})") from None


def unletterbox(det: np.ndarray, transform: tuple[float, float, float], shape) -> np.ndarray:
    """Boxes ``(n, 6)`` from letterboxed pixels back to the image's (clipped to it)."""
    r, px, py = transform
    det = det.astype(np.float64)
    det[:, [0, 2]] = ((det[:, [0, 2]] - px) / r).clip(0, shape[1])
    det[:, [1, 3]] = ((det[:, [1, 3]] - py) / r).clip(0, shape[0])
    return det


class OnnxDetector:
    """An exported AMCD in ONNX Runtime: BGR or grey uint8 images of any size in,
    ``(n, 6)`` rows (x1, y1, x2, y2, score, class) in the image's pixels out. With a
    ``classifier`` (an exported crop classifier of the same classes, at
    ``classifier`` path) the boxes the detector keeps (score ≥ ``conf``) have their class
    named by it and their score the two stages' joint one
    (:func:`~aeroinspect.detect.classify.reclassify`), as ``sim run`` scores them."""

    def __init__(
        self,
        path: Path,
        threads: int = 1,
        conf: float = 0.25,
        iou: float = 0.5,
        classifier: Path | None = None,
    ) -> None:
        self.session = session(path, threads)
        self.path, self.threads = path, threads
        meta = self.session.get_modelmeta().custom_metadata_map
        if "names" not in meta or "input_size" not in meta:
            raise InputError(f"{path}: no class names in its metadata; export it with "
                             "`aeroinspect detect export`")  # fmt: skip
        self.names: tuple[str, ...] = tuple(json.loads(meta["names"]))
        self.size = int(meta["input_size"])
        self.conf, self.iou = conf, iou
        self.classifier = None
        if classifier is not None:
            from aeroinspect.detect.classify import OnnxClassifier

            second = OnnxClassifier(classifier, threads)
            if second.config.names != self.names:
                raise InputError(
                    f"{classifier}: the classifier's classes {list(second.config.names)} are "
                    f"not the detector's {list(self.names)}; give one of the detector's "
                    "classes, or none (onboard --no-classifier)"
                )
            self.classifier = second

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        boxed, _, transform = letterbox(image, np.zeros((0, 5)), self.size)
        x = np.ascontiguousarray(boxed[None, ..., ::-1].transpose(0, 3, 1, 2), np.float32) / 255
        out = self.session.run(None, {"images": x})[0]
        det = postprocess(torch.from_numpy(out), self.conf, self.iou)[0].numpy()
        det = unletterbox(det, transform, image.shape)
        if self.classifier is not None:
            from aeroinspect.detect.classify import reclassify

            det, _ = reclassify(self.classifier, image, det)
        return det


def gflops(model: AMCD) -> float:
    """Multiply–accumulates ×2 of the convolutions at the model's input size, in GFLOPs."""
    total = 0

    def hook(module: nn.Conv2d, _inp, out: torch.Tensor) -> None:
        nonlocal total
        k = module.kernel_size[0] * module.kernel_size[1] * module.in_channels // module.groups
        total += 2 * k * out.numel()

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    size = model.config.input_size
    with torch.no_grad():
        model.eval()(torch.zeros(1, 3, size, size))
    for h in handles:
        h.remove()
    return total / 1e9


@dataclass(frozen=True)
class BenchResult:
    parameters: int
    size_mb: float
    gflops: float
    fps_torch: float
    fps_onnx: float
    fps_onnx_nms: float


def _fps(fn, runs: int) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1.0 / float(np.median(times))


def bench(model: AMCD, onnx_path: Path, runs: int = 30, threads: int = 2) -> BenchResult:
    """FPS at batch 1 and the model's input size: PyTorch, ONNX Runtime (``threads``), and
    ONNX Runtime followed by confidence filtering and NMS (conf 0.25)."""
    torch.set_num_threads(threads)
    size = model.config.input_size
    x = torch.rand(1, 3, size, size)
    wrapped = Decoded(model).eval()
    sess = session(onnx_path, threads)
    feed = {"images": x.numpy()}

    def torch_run() -> None:
        with torch.no_grad():
            wrapped(x)

    def onnx_nms() -> None:
        postprocess(torch.from_numpy(sess.run(None, feed)[0]), conf=0.25)

    return BenchResult(
        parameter_count(model),
        onnx_path.stat().st_size / 1e6,
        gflops(model),
        _fps(torch_run, runs),
        _fps(lambda: sess.run(None, feed), runs),
        _fps(onnx_nms, runs),
    )
