"""A labelled synthetic corrosion dataset: the thesis' four classes (nubby, bar, fastener,
exfoliation) pasted with soft, irregular edges onto metal-like backgrounds under varied,
often dim, lighting; written in YOLO and Pascal VOC form with a dataset YAML.

Class shapes follow the thesis' definitions: a bar patch is elongated (aspect ≥ 2), a
nubby one is not (< 2); fasteners are bolt heads; exfoliation is flaking coating."""

from pathlib import Path

import cv2
import numpy as np
import yaml

from aeroinspect.datasets.media import write_image
from aeroinspect.detect.data import write_labels
from aeroinspect.textures import (
    CORROSION_CLASSES,
    corrosion_texture,
    paint_texture,
    plate_texture,
)


def _background(rng: np.random.Generator, size: int) -> np.ndarray:
    kind = rng.integers(0, 2)
    tex = (
        plate_texture(int(rng.integers(0, 10_000)), 512)
        if kind == 0
        else paint_texture(int(rng.integers(0, 10_000)), 512)
    )
    scale = rng.uniform(0.4, 1.0)
    crop = int(512 * scale)
    x, y = rng.integers(0, 512 - crop + 1, 2)
    return cv2.resize(tex[y : y + crop, x : x + crop], (size, size))


def _blob_mask(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    """A soft irregular mask filling most of a w×h box."""
    m = np.zeros((h, w), np.float32)
    cx, cy = w / 2, h / 2
    angles = np.sort(rng.uniform(0, 2 * np.pi, 12))
    radii = rng.uniform(0.75, 1.0, 12)
    pts = np.stack(
        [cx + radii * (w / 2) * np.cos(angles), cy + radii * (h / 2) * np.sin(angles)], 1
    )
    cv2.fillPoly(m, [pts.astype(np.int32)], 1.0)
    k = max(3, (min(w, h) // 8) | 1)
    return cv2.GaussianBlur(m, (k, k), 0)


def _shape(kind: str, rng: np.random.Generator, size: int) -> tuple[int, int]:
    base = rng.uniform(0.08, 0.28) * size
    if kind == "bar":
        aspect = rng.uniform(2.2, 4.0)
        w, h = base * np.sqrt(aspect) * 1.3, base / np.sqrt(aspect) * 1.3
        return (int(w), int(h)) if rng.random() < 0.5 else (int(h), int(w))
    aspect = rng.uniform(0.7, 1.4)
    return int(base * np.sqrt(aspect)), int(base / np.sqrt(aspect))


def synth_image(
    rng: np.random.Generator, size: int = 320, max_objects: int = 5
) -> tuple[np.ndarray, list[tuple[int, float, float, float, float]]]:
    """A BGR image and its boxes (class index, x1, y1, x2, y2)."""
    img = _background(rng, size).astype(np.float32)
    boxes = []
    taken = np.zeros((size, size), bool)
    for _ in range(int(rng.integers(1, max_objects + 1))):
        cls = int(rng.integers(0, len(CORROSION_CLASSES)))
        kind = CORROSION_CLASSES[cls]
        w, h = _shape(kind, rng, size)
        w, h = max(w, 10), max(h, 10)
        if w >= size - 4 or h >= size - 4:
            continue
        x, y = int(rng.integers(0, size - w)), int(rng.integers(0, size - h))
        if taken[y : y + h, x : x + w].mean() > 0.2:
            continue
        tex = corrosion_texture(kind, int(rng.integers(0, 10_000)), 256)
        patch = cv2.resize(tex, (w, h)).astype(np.float32)[..., ::-1]  # RGB → BGR
        mask = (
            _blob_mask(rng, w, h)[..., None]
            if kind != "fastener"
            else np.ones((h, w, 1), np.float32)
        )
        region = img[y : y + h, x : x + w]
        img[y : y + h, x : x + w] = region * (1 - mask) + patch * mask
        taken[y : y + h, x : x + w] = True
        boxes.append((cls, float(x), float(y), float(x + w), float(y + h)))
    # lighting: a spotlight falloff and an overall level, often dim; then sensor noise
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    cx, cy = rng.uniform(0.2, 0.8, 2)
    spot = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / rng.uniform(0.1, 0.6))
    level = rng.uniform(0.12, 1.0) if rng.random() < 0.7 else rng.uniform(0.8, 1.3)
    img = img * (level * (0.35 + 0.65 * spot))[..., None]
    img += rng.normal(0, rng.uniform(0.5, 3.0), img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), boxes


def write_synth(root: Path, counts: dict[str, int], size: int = 320, seed: int = 0) -> Path:
    """Write ``counts`` images per split (e.g. {"train": 200, "val": 50}) under ``root``
    in YOLO layout (images/<split>, labels/<split>) with VOC XML beside the YOLO labels
    (annotations/<split>); returns the dataset YAML."""
    rng = np.random.default_rng(seed)
    names = list(CORROSION_CLASSES)
    for split, n in counts.items():
        for i in range(n):
            img, boxes = synth_image(rng, size)
            name = f"{split}_{i:05d}"
            write_image(root / "images" / split / f"{name}.png", img)
            write_labels(root, split, name, f"{name}.png", (size, size), boxes, names)
    spec = {"path": ".", "names": names} | {s: f"images/{s}" for s in counts}
    path = root / "data.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path
