"""From network outputs to keypoints: heatmap, non-maximum suppression, border removal,
top-k, and descriptors sampled bilinearly from the coarse map and L2-normalised."""

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional

from aeroinspect.errors import InputError
from aeroinspect.features.learned.model import heatmap


@dataclass(frozen=True)
class Keypoints:
    """``xy (N, 2)`` float pixels, ``scores (N,)`` and ``descriptors (N, D)`` float32 unit
    vectors (``(N, 0)`` for a detector-only network), strongest first."""

    xy: np.ndarray
    scores: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)


def nms(heat: torch.Tensor, radius: int = 4) -> torch.Tensor:
    """``(B, H, W)`` → the same with everything but local maxima in a (2r+1)² window set
    to zero (ties all kept). The window maximum is OpenCV's separable grey dilation (what
    ``max_pool2d`` with stride 1 computes, exactly, at a fraction of its time on a CPU)."""
    size = 2 * radius + 1
    kernel = np.ones((size, size), np.uint8)
    maps = heat.detach().cpu().numpy().astype(np.float32, copy=False)
    peak = np.stack([cv2.dilate(m, kernel, borderType=cv2.BORDER_REPLICATE) for m in maps])
    return torch.where(heat == torch.from_numpy(peak).to(heat), heat, torch.zeros_like(heat))


def select(
    heat: torch.Tensor,
    threshold: float,
    radius: int,
    border: int,
    top_k: int | None,
    subpixel: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints of one ``(H, W)`` heatmap: local maxima above ``threshold``, at least
    ``border`` px inside the image, the ``top_k`` strongest. Returns ``xy``, ``scores``.
    ``subpixel``: each maximum moves to the peak of the parabola through it and its two
    neighbours, along x and along y (at most half a pixel)."""
    h = nms(heat[None], radius)[0] if radius > 0 else heat.clone()
    if border > 0:
        h[:border], h[-border:], h[:, :border], h[:, -border:] = 0, 0, 0, 0
    ys, xs = torch.nonzero(h > threshold, as_tuple=True)
    scores = h[ys, xs]
    order = torch.argsort(scores, descending=True)
    if top_k is not None:
        order = order[:top_k]
    xy = torch.stack([xs[order], ys[order]], 1).float().numpy()
    if subpixel and len(xy):
        xy = xy + _parabola_offsets(heat.numpy(), xy.astype(np.int64))
    return xy, scores[order].numpy()


def _parabola_offsets(heat: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Sub-pixel offsets ``(N, 2)`` of integer maxima ``xy`` (at least 1 px inside)."""
    x, y = xy[:, 0], xy[:, 1]
    centre = heat[y, x]
    offsets = []
    for before, after in ((heat[y, x - 1], heat[y, x + 1]), (heat[y - 1, x], heat[y + 1, x])):
        curve = before - 2 * centre + after  # ≤ 0 at a maximum
        peaked = curve < -1e-12
        step = np.where(peaked, 0.5 * (before - after) / np.where(peaked, curve, -1.0), 0.0)
        offsets.append(np.clip(step, -0.5, 0.5))
    return np.stack(offsets, 1).astype(np.float32)


def sample_map(desc: torch.Tensor, xy: torch.Tensor, cell: int = 8) -> torch.Tensor:
    """Descriptors at pixel positions ``xy (B, N, 2)`` from a ``(B, D, H/cell, W/cell)``
    map, bilinearly interpolated (cell centres at ``cell/2 − 0.5``), L2-normalised:
    ``(B, N, D)``. Differentiable; training samples exactly as extraction does."""
    _, _, hc, wc = desc.shape
    gx = (xy[..., 0] - (cell / 2 - 0.5)) / (wc * cell - cell) * 2 - 1
    gy = (xy[..., 1] - (cell / 2 - 0.5)) / (hc * cell - cell) * 2 - 1
    grid = torch.stack([gx, gy], -1)[:, None]
    d = functional.grid_sample(desc, grid, mode="bilinear", align_corners=True)[:, :, 0]
    return functional.normalize(d.transpose(1, 2), dim=2)


def sample_descriptors(desc: torch.Tensor, xy: np.ndarray, cell: int = 8) -> np.ndarray:
    """:func:`sample_map` for one image: ``(1, D, Hc, Wc)`` and ``xy (N, 2)`` → ``(N, D)``
    float32."""
    if len(xy) == 0:
        return np.zeros((0, desc.shape[1]), np.float32)
    p = torch.from_numpy(xy).float()[None]
    return sample_map(desc, p, cell)[0].numpy().astype(np.float32)


@dataclass(frozen=True)
class ExtractConfig:
    """``threshold`` on the heatmap (SuperPoint: 0.015; 1/65 is the uniform level),
    NMS radius, border (≥ 1 with ``subpixel``), top-k (None: all), and ``subpixel``
    refinement (see :func:`select`; SuperPoint's protocol keeps whole pixels)."""

    threshold: float = 0.015
    nms_radius: int = 4
    border: int = 4
    top_k: int | None = 1000
    subpixel: bool = False


class KeypointExtractor:
    """A keypoint network on grey uint8 ``(H, W)`` images (H, W cropped to multiples of 8:
    the network's cells)."""

    def __init__(self, model: nn.Module, config: ExtractConfig = ExtractConfig()) -> None:
        if config.subpixel and config.border < 1:
            raise InputError("sub-pixel refinement needs a border of at least 1 px")
        self.model, self.config = model.eval(), config

    def __call__(self, image: np.ndarray) -> Keypoints:
        if image.ndim != 2 or image.dtype != np.uint8:
            raise InputError(f"keypoints need a grey uint8 image, got {image.dtype} {image.shape}")
        h, w = (image.shape[0] // 8) * 8, (image.shape[1] // 8) * 8
        x = torch.from_numpy(np.ascontiguousarray(image[:h, :w])).float()[None, None] / 255.0
        with torch.no_grad():
            out = self.model(x)
        semi, desc = out if isinstance(out, tuple) else (out, None)
        c = self.config
        xy, scores = select(heatmap(semi)[0], c.threshold, c.nms_radius, c.border, c.top_k,
                            c.subpixel)  # fmt: skip
        d = sample_descriptors(desc, xy) if desc is not None else np.zeros((len(xy), 0), np.float32)
        return Keypoints(xy, scores, d)
