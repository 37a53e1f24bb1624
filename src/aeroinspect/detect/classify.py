"""A second stage for the detector: the class of a box named from a full-resolution crop.

AMCD sees a 752×480 frame letterboxed to 320 px, where a patch 24–100 px wide is 10–43 px
and its texture (nodules, stripes, bolt heads, flakes) is gone: on rendered views of
held-out vessels its class was right for 32 % of its matched boxes, whatever their size.
Cut from the frame itself, the same boxes keep their texture. :class:`CropClassifier`, a
four-block CNN, names the class of such a crop (a margin of ``margin`` around the box,
resized to ``size``), as two-stage inspection systems classify what a detector found.
Its probabilities replace the detector's class scores (``classify``), and defect fusion
votes with them, so a close view, where the classifier is sure, outweighs a far one.

Trained (:func:`train_classifier`) on the boxes of a detector dataset (YOLO or VOC labels,
``aeroinspect sim dataset --width 752`` for the simulator's camera), with flips, quarter
turns, brightness and a few pixels of shift; validated by accuracy on the val split.
"""

import csv
import json
import math
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import onnx
import torch
from torch import nn
from torch.nn import functional

from aeroinspect.detect.data import DatasetSpec, load_sample
from aeroinspect.errors import ConfigError, InputError


@dataclass(frozen=True)
class ClassifierConfig:
    names: tuple[str, ...]
    size: int = 64  # the crop's side given to the network (px)
    margin: float = 0.15  # context around the box, a share of its side
    width: int = 32  # channels of the second block (the first has half)

    @property
    def cut(self) -> int:
        """The side a crop is cut at before its random (training) or central window."""
        return int(round(self.size * 1.125))


class CropClassifier(nn.Module):
    def __init__(self, config: ClassifierConfig) -> None:
        super().__init__()
        self.config = config
        w = config.width
        chans = (3, w // 2, w, 2 * w, 2 * w)
        layers: list[nn.Module] = []
        for i in range(4):
            layers += [nn.Conv2d(chans[i], chans[i + 1], 3, padding=1, bias=False),
                       nn.BatchNorm2d(chans[i + 1]), nn.ReLU(inplace=True)]  # fmt: skip
            layers.append(nn.MaxPool2d(2) if i < 3 else nn.AdaptiveAvgPool2d(1))
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(chans[-1], len(config.names))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x).flatten(1))


def cut(image: np.ndarray, box, config: ClassifierConfig) -> np.ndarray | None:
    """The crop of ``box`` (x1, y1, x2, y2 px) with its margin, clipped to the image and
    resized to ``config.cut`` (None: under 4 px a side)."""
    h, w = image.shape[:2]
    x1, y1, x2, y2 = (float(v) for v in box)
    mx, my = config.margin * (x2 - x1), config.margin * (y2 - y1)
    a, b = max(0, int(math.floor(x1 - mx))), max(0, int(math.floor(y1 - my)))
    c, d = min(w, int(math.ceil(x2 + mx))), min(h, int(math.ceil(y2 + my)))
    if c - a < 4 or d - b < 4:
        return None
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return cv2.resize(image[b:d, a:c], (config.cut, config.cut), interpolation=cv2.INTER_AREA)


def _tensor(crops: np.ndarray) -> torch.Tensor:
    """BGR uint8 (N, S, S, 3) → RGB float (N, 3, S, S) in [0, 1]."""
    return torch.from_numpy(crops[..., ::-1].copy()).permute(0, 3, 1, 2).float() / 255.0


def _centre(x: torch.Tensor, size: int) -> torch.Tensor:
    o = (x.shape[-1] - size) // 2
    return x[..., o : o + size, o : o + size]


def classify(
    model: "CropClassifier | OnnxClassifier", image: np.ndarray, boxes: np.ndarray
) -> np.ndarray:
    """``(n, classes)`` probabilities of the boxes (rows x1, y1, x2, y2, …) of a BGR image,
    by the network in PyTorch or in ONNX Runtime; a box too small to cut gets a uniform
    row."""
    cfg = model.config
    out = np.full((len(boxes), len(cfg.names)), 1.0 / len(cfg.names), np.float32)
    crops, rows = [], []
    for i, box in enumerate(boxes):
        c = cut(image, box[:4], cfg)
        if c is not None:
            crops.append(c)
            rows.append(i)
    if crops:
        x = _centre(_tensor(np.stack(crops)), cfg.size)
        if isinstance(model, OnnxClassifier):
            out[rows] = model.probabilities(x.numpy())
        else:
            with torch.no_grad():
                out[rows] = functional.softmax(model.eval()(x), 1).numpy()
    return out


class _Probabilities(nn.Module):
    """The classifier with its softmax, as exported."""

    def __init__(self, model: CropClassifier) -> None:
        super().__init__()
        self.model = model

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return functional.softmax(self.model(crops), 1)


def export_classifier_onnx(model: CropClassifier, path: Path, check: bool = True) -> float:
    """Write ``path`` (opset 18, a batch of any size: RGB crops in [0, 1] of the config's
    size in, class probabilities out; the config in its metadata) and return the largest
    difference between ONNX Runtime and PyTorch on random crops, checked ≤ 1e-5 when
    ``check``."""
    from aeroinspect.detect.deploy import session

    model = model.eval()
    size = model.config.size
    x = torch.rand(3, 3, size, size, generator=torch.Generator().manual_seed(0))
    wrapped = _Probabilities(model).eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    batch = torch.export.Dim("batch", min=1, max=4096)
    torch.onnx.export(wrapped, (x,), str(path), input_names=["crops"],
                      output_names=["probabilities"], opset_version=18, dynamo=True,
                      dynamic_shapes={"crops": {0: batch}}, external_data=False,
                      verbose=False)  # fmt: skip
    proto = onnx.load(str(path))
    meta = {"kind": "crop-classifier", "config": json.dumps(asdict(model.config))}
    for key, value in meta.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.save(proto, str(path))
    with torch.no_grad():
        ref = wrapped(x).numpy()
    got = session(path, 1).run(None, {"crops": x.numpy()})[0]
    diff = float(np.abs(got - ref).max())
    if check and diff > 1e-5:
        raise InputError(f"{path}: ONNX Runtime differs from PyTorch by {diff:.2e} (> 1e-5)")
    return diff


class OnnxClassifier:
    """An exported crop classifier (:func:`export_classifier_onnx`) in ONNX Runtime, for
    :func:`classify` and :func:`reclassify` where the onboard runtime runs its networks."""

    def __init__(self, path: Path, threads: int = 1) -> None:
        from aeroinspect.detect.deploy import session

        self.session = session(path, threads)
        self.path, self.threads = path, threads
        meta = self.session.get_modelmeta().custom_metadata_map
        try:
            if meta.get("kind") != "crop-classifier":
                raise ValueError("no crop-classifier metadata")
            cfg = json.loads(meta["config"])
            self.config = ClassifierConfig(**{**cfg, "names": tuple(cfg["names"])})
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{path}: not an exported crop classifier ({exc}); export it "
                             "with `aeroinspect detect export`") from None  # fmt: skip

    def probabilities(self, crops: np.ndarray) -> np.ndarray:
        """``(n, classes)`` of ``(n, 3, size, size)`` RGB crops in [0, 1]."""
        x = np.ascontiguousarray(crops, np.float32)
        return self.session.run(None, {"crops": x})[0]


def is_classifier_checkpoint(path: Path) -> bool:
    """Whether ``path`` is a checkpoint of :func:`train_classifier` (by its ``kind``)."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # not ours to judge here: the loader that is tried next says why
        return False
    return isinstance(ckpt, dict) and ckpt.get("kind") == "crop-classifier"


def reclassify(
    model: "CropClassifier | OnnxClassifier", image: np.ndarray, det: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Detections (rows x1, y1, x2, y2, score, class) with their class named by the
    classifier and their score the detector's times the classifier's probability (the
    two stages' joint score), and the detector's own scores (for its threshold)."""
    out = det.copy()
    if len(det):
        probs = classify(model, image, det)
        out[:, 5], out[:, 4] = probs.argmax(1), det[:, 4] * probs.max(1)
    return out, det[:, 4].copy()


def dataset_crops(
    spec: DatasetSpec, split: str, config: ClassifierConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every labelled box of a split, cut (:func:`cut`): crops (N, cut, cut, 3), classes
    (N,) and the boxes' shorter sides (px)."""
    crops, classes, sides = [], [], []
    for sample in spec.split(split):
        image, boxes = load_sample(sample, spec.names)
        for cls, x1, y1, x2, y2 in boxes:
            c = cut(image, (x1, y1, x2, y2), config)
            if c is not None:
                crops.append(c)
                classes.append(int(cls))
                sides.append(min(x2 - x1, y2 - y1))
    if not crops:
        raise InputError(f"{spec.root}: no labelled box in the {split} split to learn from")
    return np.stack(crops), np.array(classes, np.int64), np.array(sides, np.float64)


@dataclass(frozen=True)
class ClassifierTrainConfig:
    epochs: int = 60
    batch: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    time_budget_s: float | None = None


def _augment(x: torch.Tensor, size: int, rng: np.random.Generator) -> torch.Tensor:
    """A random ``size`` window of each crop (a few px of shift), a flip, a quarter turn
    and a brightness gain (log-uniform, ×0.5–2)."""
    n, o = len(x), x.shape[-1] - size
    out = torch.empty(n, 3, size, size)
    for i in range(n):
        dx, dy = (int(v) for v in rng.integers(0, o + 1, 2))
        w = x[i, :, dy : dy + size, dx : dx + size]
        if rng.random() < 0.5:
            w = w.flip(2)
        out[i] = torch.rot90(w, int(rng.integers(0, 4)), (1, 2))
    gain = torch.from_numpy(np.exp(rng.uniform(np.log(0.5), np.log(2.0), (n, 1, 1, 1))))
    return (out * gain.float()).clamp(0, 1)


def accuracy(model: CropClassifier, crops: np.ndarray, classes: np.ndarray) -> float:
    model.eval()
    with torch.no_grad():
        logits = torch.cat([model(_centre(_tensor(crops[i : i + 256]), model.config.size))
                            for i in range(0, len(crops), 256)])  # fmt: skip
    return float((logits.argmax(1).numpy() == classes).mean())


def train_classifier(
    spec: DatasetSpec,
    out: Path,
    config: ClassifierConfig | None = None,
    cfg: ClassifierTrainConfig = ClassifierTrainConfig(),
    progress: Callable[[dict], None] | None = None,
) -> dict:
    """Train on the train split's boxes, keep the weights of the best val accuracy (the
    train split's when there is no val split); writes ``best.pt``, ``log.csv`` and
    ``accuracy.png`` into ``out``."""
    if cfg.epochs < 1 or cfg.batch < 2:
        raise ConfigError("epochs must be ≥ 1 and batch ≥ 2")
    config = config or ClassifierConfig(spec.names)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    x_train, y_train, _ = dataset_crops(spec, "train", config)
    val_split = "val" if "val" in spec.splits else "train"
    x_val, y_val, _ = dataset_crops(spec, val_split, config)
    model = CropClassifier(config)
    opt = torch.optim.AdamW(model.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * math.ceil(len(x_train) / cfg.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=steps)
    xt, yt = _tensor(x_train), torch.from_numpy(y_train)
    out.mkdir(parents=True, exist_ok=True)
    rows, best, began = [], -1.0, time.perf_counter()
    for epoch in range(cfg.epochs):
        model.train()
        order, total, n = rng.permutation(len(xt)), 0.0, 0
        for i in range(0, len(order), cfg.batch):
            b = order[i : i + cfg.batch]
            if len(b) < 2:  # batch norm needs two
                continue
            loss = functional.cross_entropy(model(_augment(xt[b], config.size, rng)), yt[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total, n = total + float(loss.detach()) * len(b), n + len(b)
        acc = accuracy(model, x_val, y_val)
        row = {"epoch": epoch, "loss": total / max(n, 1), "val_accuracy": acc,
               "seconds": time.perf_counter() - began}  # fmt: skip
        rows.append(row)
        if acc > best:
            best = acc
            save_classifier(out / "best.pt", model, epoch, acc)
        _log(rows, out)
        if progress is not None:
            progress(row)
        if cfg.time_budget_s is not None and time.perf_counter() - began > cfg.time_budget_s:
            break
    return {"epochs": len(rows), "best_accuracy": best, "train_boxes": len(x_train),
            "val_boxes": len(x_val), "seconds": time.perf_counter() - began}  # fmt: skip


def _log(rows: list[dict], out: Path) -> None:
    with (out / "log.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    epochs = [r["epoch"] for r in rows]
    a.plot(epochs, [r["loss"] for r in rows])
    a.set_title("training loss")
    b.plot(epochs, [r["val_accuracy"] for r in rows], "C3")
    b.set_title("validation accuracy")
    for ax in (a, b):
        ax.set_xlabel("epoch")
    fig.tight_layout()
    fig.savefig(out / "accuracy.png", dpi=100)
    plt.close(fig)


def save_classifier(path: Path, model: CropClassifier, epoch: int, accuracy: float) -> None:
    state = {"model": model.state_dict(), "config": asdict(model.config), "epoch": epoch,
             "val_accuracy": accuracy, "kind": "crop-classifier"}  # fmt: skip
    staging = path.with_name(f".{path.name}.partial")
    torch.save(state, staging)
    staging.replace(path)


def load_classifier(path: Path) -> CropClassifier:
    """A classifier from a checkpoint of :func:`train_classifier` (weights only)."""
    if not path.is_file():
        raise InputError(f"{path}: no such classifier checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        if ckpt.get("kind") != "crop-classifier":
            raise ValueError("not a crop classifier")
        cfg = dict(ckpt["config"])
        model = CropClassifier(ClassifierConfig(**{**cfg, "names": tuple(cfg["names"])}))
        model.load_state_dict(ckpt["model"])
    except (KeyError, RuntimeError, TypeError, ValueError, AttributeError, EOFError,
            pickle.UnpicklingError) as exc:  # fmt: skip
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: not a crop-classifier checkpoint ({reason})") from None
    return model.eval()
