"""Homographic adaptation (SuperPoint; Eq. 6.6): a teacher's heatmap averaged over the
image and ``n_h`` random warps of it, each warped back, so that the pseudo ground truth
keeps only points the teacher finds from many viewpoints."""

import numpy as np
import torch

from aeroinspect.features.learned.extract import select
from aeroinspect.features.learned.homography import random_homography, warp_image
from aeroinspect.features.learned.model import heatmap


def teacher_heatmap(teacher: torch.nn.Module, image: np.ndarray) -> np.ndarray:
    """``(H, W)`` keypoint probabilities of a grey uint8 image (H, W multiples of 8)."""
    x = torch.from_numpy(np.ascontiguousarray(image)).float()[None, None] / 255.0
    with torch.no_grad():
        out = teacher.eval()(x)
    semi = out[0] if isinstance(out, tuple) else out
    return heatmap(semi)[0].numpy()


def adapted_heatmap(
    teacher: torch.nn.Module, image: np.ndarray, n_h: int, rng: np.random.Generator
) -> np.ndarray:
    """The mean, pixel by pixel, of the teacher's heatmap on the image and on ``n_h``
    warps of it, each warped back (pixels a warp did not see are left out of its mean)."""
    h, w = image.shape
    total = teacher_heatmap(teacher, image).astype(np.float64)
    count = np.ones((h, w))
    for _ in range(n_h):
        H = random_homography(rng, (w, h))
        warped = warp_image(image, H)
        seen = warp_image(np.ones((h, w), np.float32), H) > 0.999
        heat = teacher_heatmap(teacher, warped) * seen
        back = np.linalg.inv(H)
        total += warp_image(heat.astype(np.float32), back)
        count += warp_image(seen.astype(np.float32), back)
    return (total / np.maximum(count, 1e-6)).astype(np.float32)


def pseudo_labels(
    teacher: torch.nn.Module,
    image: np.ndarray,
    n_h: int = 20,
    seed: int = 0,
    threshold: float = 0.015,
    nms_radius: int = 4,
    top_k: int = 600,
) -> np.ndarray:
    """Keypoints ``(N, 2)`` of the adapted heatmap (NMS, threshold, top-k)."""
    heat = adapted_heatmap(teacher, image, n_h, np.random.default_rng(seed))
    xy, _ = select(torch.from_numpy(heat), threshold, nms_radius, 4, top_k)
    return xy
