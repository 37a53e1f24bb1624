"""Distilling a trained keypoint network into another of the same shape: the student
learns the teacher's outputs, not pseudo labels. This is how the ReLU network
is made from the ELU one of SPEC §4 (see :class:`~aeroinspect.features.learned.model.LightConfig`):
the student starts from the teacher's weights with the activation swapped, and learns on
random crops of unlabelled images, photometrically augmented and warped by random
homographies, with the teacher run on the very same input.

Two terms per cell, averaged over the cells of the batch:

- detector: the KL divergence from the teacher's 65-bin softmax to the student's (the
  :func:`~aeroinspect.features.learned.train.distill_loss` of training);
- descriptor: the squared difference of the two coarse descriptor vectors over the
  teacher's norm, ``‖s − t‖² / ‖t‖²``. Extraction samples the raw map bilinearly and
  normalises afterwards, so the raw vectors, not only their directions, must agree.

Batch norms are frozen (their statistics, and the folded ones of a network read back from
ONNX, stay as they are), so student and teacher normalise alike from the first step. A
held-out tenth of the images measures agreement as extraction sees it: the share of the
teacher's keypoints the student finds within 1 px, and the mean cosine of their
descriptors there.
"""

import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from aeroinspect.errors import InputError
from aeroinspect.features.learned.extract import ExtractConfig, KeypointExtractor
from aeroinspect.features.learned.homography import random_homography, warp_image
from aeroinspect.features.learned.model import ACTIVATIONS, LightKeypointNet
from aeroinspect.features.learned.train import (
    TrainConfig,
    cosine_lr,
    photometric,
    random_crop,
    write_checkpoint,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DistillConfig:
    """``steps`` or ``seconds`` (whichever ends first) of Adam at ``lr`` with a cosine decay
    to ``lr × lr_floor``, ``batch`` crops of ``crop`` (H, W) a step; ``desc_weight``
    weights the descriptor term; ``darkest`` the darkening augmentation (as training);
    ``check_every`` steps the held-out agreement is measured (and the checkpoint
    written)."""

    steps: int = 2000
    batch: int = 16
    lr: float = 1e-4
    lr_floor: float = TrainConfig.lr_floor
    crop: tuple[int, int] = (128, 160)
    seconds: float | None = None
    seed: int = 0
    darkest: float = TrainConfig.darkest
    desc_weight: float = 1.0
    log_every: int = 10
    check_every: int = 250


def freeze_batch_norms(model: nn.Module) -> nn.Module:
    """Put ``model``'s batch norms in eval mode (their running statistics used, not
    updated; their scale and shift still learn). Returns ``model``."""
    for m in model.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.eval()
    return model


def student_of(teacher: LightKeypointNet, activation: str) -> LightKeypointNet:
    """A copy of ``teacher`` (weights and shape) with ``activation`` in place of its own."""
    if activation not in ACTIVATIONS:
        raise InputError(f"activation {activation!r}: expected one of {', '.join(ACTIVATIONS)}")
    student = LightKeypointNet(replace(teacher.config, activation=activation))
    student.load_state_dict(teacher.state_dict())
    return student


def distill_terms(
    semi_s: torch.Tensor, desc_s: torch.Tensor, semi_t: torch.Tensor, desc_t: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The detector and descriptor terms (see the module), each a mean over cells."""
    kl = functional.kl_div(
        functional.log_softmax(semi_s, 1), functional.log_softmax(semi_t, 1),
        reduction="none", log_target=True,
    ).sum(1)  # fmt: skip
    norm = (desc_t * desc_t).sum(1).clamp(min=1e-12)
    rel = ((desc_s - desc_t) ** 2).sum(1) / norm
    return kl.mean(), rel.mean()


def _batch(images: list[np.ndarray], rng: np.random.Generator, c: DistillConfig) -> torch.Tensor:
    """``(B, 1, H, W)`` crops in [0, 1]: each a random window, warped by a random
    homography half of the time, photometrically augmented."""
    h, w = c.crop
    out = []
    for i in rng.integers(0, len(images), c.batch):
        crop, _, _ = random_crop(images[i], np.zeros((0, 2)), c.crop, rng)
        if rng.random() < 0.5:
            crop = warp_image(crop, random_homography(rng, (w, h)))
        out.append(photometric(crop, rng, c.darkest))
    return torch.from_numpy(np.stack(out)).float()[:, None] / 255.0


def agreement(
    student: nn.Module, teacher: nn.Module, images: list[np.ndarray], radius: float = 1.0
) -> dict[str, float]:
    """On whole ``images``, extracted as the front end extracts (1000 keypoints): the share
    of the teacher's keypoints with one of the student's within ``radius`` px, and the
    mean cosine of the two descriptors at the teacher's keypoints that have one."""
    config = ExtractConfig(0.005, nms_radius=4, border=8, top_k=1000, subpixel=True)
    found, total, cosines = 0, 0, []
    of_teacher, of_student = KeypointExtractor(teacher, config), KeypointExtractor(student, config)
    for image in images:
        t, s = of_teacher(image), of_student(image)
        if not len(t) or not len(s):
            total += len(t)
            continue
        d = np.linalg.norm(t.xy[:, None] - s.xy[None], axis=2)
        nearest = d.argmin(1)
        hit = d[np.arange(len(t)), nearest] <= radius
        found += int(hit.sum())
        total += len(t)
        cosines += list((t.descriptors[hit] * s.descriptors[nearest[hit]]).sum(1))
    return {
        "found": found / max(total, 1),
        "cosine": float(np.mean(cosines)) if cosines else 0.0,
    }


def _onnx_twin(teacher: LightKeypointNet):
    """The teacher in ONNX Runtime (exported to a temporary file): its targets for a
    batch of crops cost a sixth of a PyTorch forward pass here (torchvision's CPU
    deformable convolution is slow)."""
    from aeroinspect.features.learned.deploy import OnnxKeypointNet, export_onnx

    with tempfile.TemporaryDirectory() as tmp:
        return OnnxKeypointNet(export_onnx(teacher, Path(tmp) / "teacher.onnx"))


def check_distill(images: list[np.ndarray], config: DistillConfig) -> None:
    """Raise :class:`InputError` for input :func:`distill` cannot use."""
    if len(images) < 2:
        raise InputError("distillation needs at least two images (one is held out)")
    h, w = config.crop
    if h % 8 or w % 8:
        raise InputError(f"crop {w}x{h}: expected multiples of 8")
    small = [im.shape for im in images if im.shape[0] < h or im.shape[1] < w]
    if small:
        shape = f"{small[0][1]}x{small[0][0]}"
        raise InputError(f"an image of {shape} is smaller than the crop {w}x{h}")
    if config.steps < 1 or config.batch < 1 or config.lr <= 0:
        raise InputError("steps, batch and lr must be positive")
    if config.log_every < 1 or config.check_every < 1:
        raise InputError("log_every and check_every must be at least 1")


def distill(
    teacher: LightKeypointNet,
    images: list[np.ndarray],
    out: Path,
    activation: str = "relu",
    config: DistillConfig = DistillConfig(),
    progress: Callable[[int, dict], None] | None = None,
    init: LightKeypointNet | None = None,
) -> list[dict]:
    """Train a student of ``teacher`` with ``activation`` on grey uint8 ``images``; writes
    ``out/last.pt`` (a ``keypoints train`` checkpoint: ``keypoints export`` and the
    ``learned`` front end take it), ``log.csv`` and ``loss.png``. The log rows hold the
    loss terms and, every ``check_every`` steps and at the end, the held-out agreement
    (``found``, ``cosine``; the student before any step is the first). ``init``: the
    student to go on from (an earlier run's, of the teacher's shape and with
    ``activation``) instead of the teacher's weights. Returns the rows."""
    check_distill(images, config)
    if init is not None and init.config != replace(teacher.config, activation=activation):
        raise InputError(
            f"the student to go on from is a {init.config}, not the teacher's shape with "
            f"activation {activation!r}"
        )
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(images))
    n_held = max(1, len(images) // 10)
    held = [images[i] for i in order[:n_held]][:20]  # 20 at most: agreement takes ~0.1 s each
    train_images = [images[i] for i in order[n_held:]]
    teacher = teacher.eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    student = student_of(teacher, activation) if init is None else init
    targets = _onnx_twin(teacher)
    opt = torch.optim.Adam(student.parameters(), lr=config.lr)
    out.mkdir(parents=True, exist_ok=True)

    def check() -> dict[str, float]:
        with torch.no_grad():
            return agreement(student.eval(), teacher, held)

    rows: list[dict] = [{"step": 0, "seconds": 0.0, **check()}]
    log.info("distillation: before training %s", rows[0])
    began = time.perf_counter()
    for step in range(1, config.steps + 1):
        lr = cosine_lr(opt, config.lr, config.lr_floor, step, config.steps, config.seconds,
                       time.perf_counter() - began)  # fmt: skip
        x = _batch(train_images, rng, config)
        semi_t, desc_t = (torch.cat(t) for t in zip(*(targets(xi[None]) for xi in x), strict=True))
        freeze_batch_norms(student.train())
        semi_s, desc_s = student(x)
        det, desc = distill_terms(semi_s, desc_s, semi_t, desc_t)
        loss = det + config.desc_weight * desc
        opt.zero_grad()
        loss.backward()
        opt.step()
        out_of_time = config.seconds is not None and time.perf_counter() - began > config.seconds
        last = step == config.steps or out_of_time
        if step % config.log_every == 0 or step == 1 or last:
            row = {"step": step, "seconds": round(time.perf_counter() - began, 2),
                   "loss": loss.item(), "detector": det.item(), "descriptor": desc.item(),
                   "lr": lr}  # fmt: skip
            if step % config.check_every == 0 or last:
                row.update(check())
                log.info("distillation step %d: %s", step, row)
                _save(out, student, config, activation, [*rows, row])
            rows.append(row)
            if progress is not None:
                progress(step, row)
        if last:  # the last step always checks and saves
            break
    return rows


def _save(out: Path, student: LightKeypointNet, config: DistillConfig, activation: str,
          rows: list[dict]) -> None:  # fmt: skip
    """``last.pt``, the log and the loss curve (the rows of training steps)."""
    payload = {"model": student.state_dict(), "config": asdict(student.config),
               "distill": {**asdict(config), "activation": activation}}  # fmt: skip
    write_checkpoint(out, payload, [r for r in rows if "loss" in r])
