"""From network outputs to keypoints: heatmap, non-maximum suppression, border removal,
top-k, and descriptors sampled bilinearly from the coarse map and L2-normalised."""

from dataclasses import dataclass

import cv2
import numba as nb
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


@nb.njit(cache=True, nogil=True)
def sample_cells(cells: np.ndarray, xy: np.ndarray, hc: int, wc: int, cell: int) -> np.ndarray:
    """:func:`sample_map`'s arithmetic for one map, compiled: ``cells (hc·wc, D)`` (the
    map cell-major), pixel positions ``xy (N, 2)`` → ``(N, D)`` unit vectors, bilinear
    with zero padding as ``grid_sample`` with ``align_corners=True`` samples them."""
    n, d = xy.shape[0], cells.shape[1]
    out = np.zeros((n, d), np.float32)
    half = np.float32(cell / 2 - 0.5)
    span_x, span_y = np.float32(wc * cell - cell), np.float32(hc * cell - cell)
    one, two = np.float32(1.0), np.float32(2.0)
    for i in range(n):
        gx = (xy[i, 0] - half) / span_x * two - one
        gy = (xy[i, 1] - half) / span_y * two - one
        ix = (gx + one) / two * np.float32(wc - 1)
        iy = (gy + one) / two * np.float32(hc - 1)
        x0, y0 = int(np.floor(ix)), int(np.floor(iy))
        fx, fy = ix - np.float32(x0), iy - np.float32(y0)
        for dy in range(2):
            row = y0 + dy
            if row < 0 or row >= hc:
                continue
            wy = fy if dy else one - fy
            for dx in range(2):
                col = x0 + dx
                if col < 0 or col >= wc:
                    continue
                weight = wy * (fx if dx else one - fx)
                q = row * wc + col
                for k in range(d):
                    out[i, k] += weight * cells[q, k]
        norm = np.float32(0.0)
        for k in range(d):
            norm += out[i, k] * out[i, k]
        norm = max(np.sqrt(norm), np.float32(1e-12))
        for k in range(d):
            out[i, k] /= norm
    return out


def sample_descriptors(desc: torch.Tensor, xy: np.ndarray, cell: int = 8) -> np.ndarray:
    """:func:`sample_map` for one image: ``(1, D, Hc, Wc)`` and ``xy (N, 2)`` → ``(N, D)``
    float32, computed by a compiled kernel (the same sampling, float32 throughout; within
    1e-6 of ``grid_sample``'s, half its time on 1000 points)."""
    _, d, hc, wc = desc.shape
    if len(xy) == 0:
        return np.zeros((0, d), np.float32)
    cells = np.ascontiguousarray(desc[0].numpy().reshape(d, hc * wc).T, np.float32)
    return sample_cells(cells, np.ascontiguousarray(xy, np.float32), hc, wc, cell)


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
