"""Detection datasets: a dataset YAML over Pascal VOC XML (what labelImg writes) or YOLO
txt folders, detected automatically; letterboxing and augmentation.

Dataset YAML (Ultralytics' layout)::

    path: /data/corrosion        # root; the other paths are relative to it
    train: images/train          # a folder of images, a .txt file listing them, or a list
                                 # of either (several datasets' images trained on together)
    val: images/val
    test: images/test            # optional
    names: [nubby, bar, fastener, exfoliation]   # or {0: nubby, 1: bar, …}

Labels for ``…/images/<sub>/x.jpg``: YOLO ``…/labels/<sub>/x.txt`` (``class xc yc w h``,
normalised; an empty file means no object), or VOC ``x.xml`` beside the image or in a
sibling ``annotations`` / ``Annotations`` folder (``JPEGImages`` → ``Annotations``).
"""

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from defusedxml import ElementTree
from defusedxml.common import DefusedXmlException

from aeroinspect.config import load_yaml
from aeroinspect.datasets.media import IMAGE_SUFFIXES, read_image
from aeroinspect.errors import ConfigError, InputError, read_text

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Sample:
    image: Path
    label: Path | None
    kind: str  # "voc" | "yolo"


@dataclass(frozen=True)
class DatasetSpec:
    root: Path
    names: tuple[str, ...]
    splits: dict[str, list[Sample]]

    def split(self, name: str) -> list[Sample]:
        if name not in self.splits:
            raise ConfigError(f"{self.root}: the dataset has no {name!r} split")
        return self.splits[name]


def _names(value: object, path: Path) -> tuple[str, ...]:
    if isinstance(value, dict):
        keys = sorted(value, key=str) if any(type(k) is not int for k in value) else sorted(value)
        if keys != list(range(len(keys))):
            raise ConfigError(f"{path}: names must be numbered 0..N-1, got {keys}")
        return tuple(str(value[k]) for k in keys)
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise ConfigError(f"{path}: names must be a non-empty list or {{id: name}} mapping")


def _images(entry: Path, yaml_path: Path) -> list[Path]:
    if entry.suffix == ".txt":
        if not entry.is_file():
            raise InputError(f"{yaml_path}: list file {entry} does not exist")
        lines = [ln.strip() for ln in read_text(entry).splitlines() if ln.strip()]
        files = [(entry.parent / ln) if not Path(ln).is_absolute() else Path(ln) for ln in lines]
    elif entry.is_dir():
        files = sorted(p for p in entry.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    else:
        raise InputError(f"{yaml_path}: {entry} is neither a folder nor a .txt list")
    if not files:
        raise InputError(f"{yaml_path}: {entry} holds no images")
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise InputError(f"{yaml_path}: image {missing[0]} does not exist")
    return files


def _replace_part(path: Path, old: tuple[str, ...], new: str) -> Path | None:
    parts = list(path.parts)
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] in old:
            parts[i] = new
            return Path(*parts)
    return None


def label_for(image: Path) -> Sample:
    """The label file of an image, by the layouts above (no label file: no objects is
    only allowed for YOLO, whose empty files are explicit)."""
    yolo = _replace_part(image, ("images",), "labels")
    if yolo is not None and yolo.with_suffix(".txt").is_file():
        return Sample(image, yolo.with_suffix(".txt"), "yolo")
    candidates = [image.with_suffix(".xml")]
    for old, new in (
        (("images",), "annotations"),
        (("images",), "Annotations"),
        (("JPEGImages",), "Annotations"),
    ):
        alt = _replace_part(image, old, new)
        if alt is not None:
            candidates.append(alt.with_suffix(".xml"))
    for c in candidates:
        if c.is_file():
            return Sample(image, c, "voc")
    looked = f"{yolo.with_suffix('.txt')} and " if yolo else ""
    raise InputError(f"{image}: no label file (looked for {looked}{candidates[0]})")


def load_dataset(path: Path) -> DatasetSpec:
    """Read a dataset YAML and find every split's images and labels."""
    data = load_yaml(path)
    root = Path(str(data.get("path", path.parent)))
    if not root.is_absolute():
        root = (path.parent / root).resolve()
    names = _names(data.get("names"), path)
    splits = {}
    for split in ("train", "val", "test"):
        entries = data.get(split)
        if not entries:
            continue
        if not isinstance(entries, list):
            entries = [entries]
        splits[split] = [
            label_for(img) for entry in entries for img in _images(root / str(entry), path)
        ]
    if not splits:  # (a held-out evaluation set has a test split alone)
        raise ConfigError(f"{path}: needs a train, val or test split")
    return DatasetSpec(root, names, splits)


def read_voc(path: Path, names: tuple[str, ...], size: tuple[int, int]) -> np.ndarray:
    """``(n, 5)`` float rows (class, x1, y1, x2, y2) in pixels from a VOC XML file; boxes
    that stick out of the ``size`` = (w, h) image are clipped with a warning."""
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, DefusedXmlException) as exc:
        raise InputError(f"{path}: malformed XML ({exc})") from None
    rows = []
    for obj in root.iter("object"):
        name = (obj.findtext("name") or "").strip()
        if name not in names:
            raise InputError(f"{path}: unknown class {name!r} (the dataset has {', '.join(names)})")
        box = obj.find("bndbox")
        try:
            coords = [float(box.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax")]
        except (AttributeError, TypeError, ValueError):
            raise InputError(f"{path}: object {name!r} has no valid bndbox") from None
        rows.append([names.index(name), *coords])
    return _checked(np.array(rows, float).reshape(-1, 5), size, path)


def read_yolo(path: Path, num_classes: int, size: tuple[int, int]) -> np.ndarray:
    """``(n, 5)`` rows (class, x1, y1, x2, y2) in pixels from a YOLO txt file."""
    w, h = size
    rows = []
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            cls, xc, yc, bw, bh = int(parts[0]), *map(float, parts[1:5])
        except (ValueError, IndexError):
            raise InputError(f"{path}:{lineno}: expected 'class xc yc w h', got {line!r}") from None
        if len(parts) != 5:
            raise InputError(f"{path}:{lineno}: expected 5 values, got {len(parts)}")
        if not 0 <= cls < num_classes:
            raise InputError(f"{path}:{lineno}: class {cls} is not in 0..{num_classes - 1}")
        rows.append(
            [cls, (xc - bw / 2) * w, (yc - bh / 2) * h, (xc + bw / 2) * w, (yc + bh / 2) * h]
        )
    return _checked(np.array(rows, float).reshape(-1, 5), size, path)


def _checked(boxes: np.ndarray, size: tuple[int, int], path: Path) -> np.ndarray:
    w, h = size
    if len(boxes) == 0:
        return boxes
    if not np.all(np.isfinite(boxes)):
        raise InputError(f"{path}: a box coordinate is not a number")
    if np.any(boxes[:, 3] <= boxes[:, 1]) or np.any(boxes[:, 4] <= boxes[:, 2]):
        raise InputError(f"{path}: a box has zero or negative size")
    clipped = boxes.copy()
    clipped[:, [1, 3]] = clipped[:, [1, 3]].clip(0, w)
    clipped[:, [2, 4]] = clipped[:, [2, 4]].clip(0, h)
    if np.abs(clipped - boxes).max() > 0.5:  # rounding at the border is not worth a warning
        log.warning("%s: boxes outside the %dx%d image were clipped", path, w, h)
        if np.any(clipped[:, 3] - clipped[:, 1] < 1) or np.any(clipped[:, 4] - clipped[:, 2] < 1):
            raise InputError(f"{path}: a box lies outside the {w}x{h} image")
    return clipped


def write_labels(
    root: Path,
    split: str,
    name: str,
    image: str,
    size: tuple[int, int],
    boxes,
    names: tuple[str, ...],
    truncated=None,
) -> None:
    """The labels of one image in both layouts :func:`label_for` reads: YOLO
    ``root/labels/<split>/<name>.txt`` and VOC ``root/annotations/<split>/<name>.xml``.
    ``boxes``: rows (class index, x1, y1, x2, y2) in pixels of the ``size`` = (w, h)
    ``image`` (its file name); ``truncated``: per box, whether the image cuts it off (VOC's
    flag; all 0 when not given)."""
    w, h = size
    rows = [(int(c), float(x1), float(y1), float(x2), float(y2)) for c, x1, y1, x2, y2 in boxes]
    lines = [
        " ".join([str(c), *(f"{v:.6f}" for v in ((x1 + x2) / 2 / w, (y1 + y2) / 2 / h,
                                                  (x2 - x1) / w, (y2 - y1) / h))])
        for c, x1, y1, x2, y2 in rows
    ]  # fmt: skip
    (root / "labels" / split).mkdir(parents=True, exist_ok=True)
    (root / "labels" / split / f"{name}.txt").write_text("\n".join(lines) + ("\n" if lines else ""))
    flags = [0] * len(rows) if truncated is None else [int(bool(t)) for t in truncated]
    objects = "".join(
        f"<object><name>{names[c]}</name><truncated>{t}</truncated><difficult>0</difficult>"
        f"<bndbox><xmin>{x1:.0f}</xmin><ymin>{y1:.0f}</ymin><xmax>{x2:.0f}</xmax>"
        f"<ymax>{y2:.0f}</ymax></bndbox></object>"
        for (c, x1, y1, x2, y2), t in zip(rows, flags, strict=True)
    )
    (root / "annotations" / split).mkdir(parents=True, exist_ok=True)
    (root / "annotations" / split / f"{name}.xml").write_text(
        f"<annotation><filename>{image}</filename><size><width>{w}</width><height>{h}"
        f"</height><depth>3</depth></size>{objects}</annotation>\n"
    )


def load_sample(sample: Sample, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The image (BGR uint8) and its boxes."""
    image = read_image(sample.image)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    size = (image.shape[1], image.shape[0])
    if sample.kind == "yolo":
        boxes = read_yolo(sample.label, len(names), size)
    else:
        boxes = read_voc(sample.label, names, size)
    return image, boxes


def letterbox(
    image: np.ndarray, boxes: np.ndarray, size: int
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """Resize keeping the aspect ratio and pad to ``size``×``size`` (grey 114); boxes
    follow. Returns the image, boxes and (scale, pad_x, pad_y) to undo it."""
    h, w = image.shape[:2]
    r = size / max(h, w)
    nw, nh = round(w * r), round(h * r)
    resized = cv2.resize(
        image, (nw, nh), interpolation=cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR
    )
    out = np.full((size, size, 3), 114, np.uint8)
    px, py = (size - nw) // 2, (size - nh) // 2
    out[py : py + nh, px : px + nw] = resized
    b = boxes.copy()
    if len(b):
        b[:, [1, 3]] = b[:, [1, 3]] * r + px
        b[:, [2, 4]] = b[:, [2, 4]] * r + py
    return out, b, (r, px, py)


@dataclass(frozen=True)
class Augment:
    """Training augmentation: flips, HSV jitter, brightness (often strong darkening),
    random scale and translation, optional mosaic of four images. Seeded by the caller."""

    flip_lr: float = 0.5
    flip_ud: float = 0.1
    hue: float = 0.015
    saturation: float = 0.5
    value: float = 0.3
    darken: float = 0.5  # probability of darkening
    darken_range: tuple[float, float] = (0.1, 0.6)
    scale: tuple[float, float] = (0.6, 1.4)
    translate: float = 0.1
    mosaic: float = 0.0


def augment(
    image: np.ndarray, boxes: np.ndarray, cfg: Augment, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``cfg`` to a letterboxed square image and its boxes (pixel rows)."""
    size = image.shape[0]
    b = boxes.copy()
    s = rng.uniform(*cfg.scale)
    tx, ty = rng.uniform(-cfg.translate, cfg.translate, 2) * size
    M = np.array([[s, 0, (1 - s) * size / 2 + tx], [0, s, (1 - s) * size / 2 + ty]])
    image = cv2.warpAffine(image, M, (size, size), borderValue=(114, 114, 114))
    if len(b):
        b[:, [1, 3]] = b[:, [1, 3]] * s + M[0, 2]
        b[:, [2, 4]] = b[:, [2, 4]] * s + M[1, 2]
        area = (b[:, 3] - b[:, 1]) * (b[:, 4] - b[:, 2])
        b[:, 1:5] = b[:, 1:5].clip(0, size)
        kept = (b[:, 3] - b[:, 1]) * (b[:, 4] - b[:, 2])
        b = b[(kept > 0.3 * area) & (b[:, 3] - b[:, 1] > 2) & (b[:, 4] - b[:, 2] > 2)]
    if rng.random() < cfg.flip_lr:
        image = image[:, ::-1]
        b[:, [1, 3]] = size - b[:, [3, 1]]
    if rng.random() < cfg.flip_ud:
        image = image[::-1]
        b[:, [2, 4]] = size - b[:, [4, 2]]
    hsv = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2HSV).astype(np.float32)
    gains = 1 + rng.uniform(-1, 1, 3) * [cfg.hue, cfg.saturation, cfg.value]
    hsv[..., 0] = (hsv[..., 0] * gains[0]) % 180
    hsv[..., 1:] *= gains[1:]
    if rng.random() < cfg.darken:
        hsv[..., 2] *= rng.uniform(*cfg.darken_range)
    image = cv2.cvtColor(np.clip(hsv, 0, 255).astype(np.uint8), cv2.COLOR_HSV2BGR)
    return image, b


def mosaic(items: list[tuple[np.ndarray, np.ndarray]], size: int) -> tuple[np.ndarray, np.ndarray]:
    """Four letterboxed images as the quadrants of one (each shrunk to half size)."""
    out = np.full((size, size, 3), 114, np.uint8)
    half = size // 2
    rows = []
    for k, (img, boxes) in enumerate(items[:4]):
        ox, oy = (k % 2) * half, (k // 2) * half
        out[oy : oy + half, ox : ox + half] = cv2.resize(img, (half, half))
        b = boxes.copy()
        b[:, 1:5] = b[:, 1:5] / 2 + [ox, oy, ox, oy]
        rows.append(b)
    return out, np.vstack(rows) if rows else np.zeros((0, 5))


def kmeans_anchors(
    spec: DatasetSpec, size: int, k: int = 9, seed: int = 0, iters: int = 100
) -> np.ndarray:
    """``(k, 2)`` anchors (w, h in pixels at input ``size``, sorted by area) by k-means on
    the letterboxed train boxes with 1 − IoU as the distance (YOLOv2's)."""
    wh = []
    for sample in spec.split("train"):
        image, boxes = load_sample(sample, spec.names)
        r = size / max(image.shape[:2])
        wh.append((boxes[:, 3:5] - boxes[:, 1:3]) * r)
    return fit_anchors(np.vstack(wh), spec.root, k, seed, iters)


def fit_anchors(
    wh: np.ndarray, source: Path, k: int = 9, seed: int = 0, iters: int = 100
) -> np.ndarray:
    """:func:`kmeans_anchors` on box sizes ``wh`` ``(N, 2)`` already at the input size
    (``source`` names the data in the error for too few boxes)."""
    if len(wh) < k:
        raise InputError(f"{source}: only {len(wh)} boxes for {k} anchors")
    rng = np.random.default_rng(seed)
    centres = wh[rng.choice(len(wh), k, replace=False)]
    for _ in range(iters):
        inter = np.minimum(wh[:, None], centres[None]).prod(-1)
        iou = inter / (wh.prod(-1)[:, None] + centres.prod(-1)[None] - inter)
        assign = iou.argmax(1)
        new = np.array(
            [np.median(wh[assign == j], 0) if np.any(assign == j) else centres[j] for j in range(k)]
        )
        if np.allclose(new, centres):
            break
        centres = new
    return centres[np.argsort(centres.prod(-1))]
