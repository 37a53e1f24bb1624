"""A teacher of our own, for users without the MagicPoint weights: MagicPoint's recipe —
SuperPoint's detector trained on synthetic shapes whose corners are known — with the
images drawn fresh for every step (:func:`synthetic_shapes`), each under a random
homography, darkening, blur and noise. The result labels images through homographic
adaptation exactly as the MIT teacher does (:func:`load_teacher` opens either)."""

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from aeroinspect.errors import InputError
from aeroinspect.features.learned.data import synthetic_shapes
from aeroinspect.features.learned.homography import (
    inside,
    random_homography,
    warp_image,
    warp_points,
)
from aeroinspect.features.learned.model import (
    LightConfig,
    LightKeypointNet,
    MagicPoint,
    load_magicpoint,
    read_checkpoint,
)
from aeroinspect.features.learned.train import (
    cell_labels,
    cosine_lr,
    detector_loss,
    keypoint_map,
    photometric,
    write_log,
)

ARCHS = ("magicpoint", "light")


@dataclass(frozen=True)
class TeacherConfig:
    """``arch``: ``magicpoint`` (SuperPoint's VGG detector, as the MIT teacher) or
    ``light`` (our network's detector, ~10× cheaper to train on a CPU); images of
    ``size`` (W, H) drawn fresh each step; Adam with a cosine decay."""

    arch: str = "magicpoint"
    steps: int = 2000
    batch: int = 16
    lr: float = 1e-3
    size: tuple[int, int] = (160, 120)
    seconds: float | None = None
    seed: int = 0
    log_every: int = 10


def _sample(rng: np.random.Generator, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    image, xy = synthetic_shapes(int(rng.integers(0, 2**31)), size)
    H = random_homography(rng, size)
    warped = warp_image(image, H)
    xy = warp_points(xy, H)
    return photometric(warped, rng), xy[inside(xy, size)]


class _Detector(nn.Module):
    """Our network's detector output alone (a teacher needs no descriptor)."""

    def __init__(self, net: LightKeypointNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net.detector(self.net.encoder(x))


def _network(arch: str) -> nn.Module:
    if arch not in ARCHS:
        raise InputError(f"unknown teacher architecture {arch!r}; choose one of {ARCHS}")
    return MagicPoint() if arch == "magicpoint" else _Detector(LightKeypointNet(LightConfig()))


def train_teacher(
    out: Path,
    config: TeacherConfig = TeacherConfig(),
    progress: Callable[[int, dict], None] | None = None,
) -> list[dict]:
    """Train a teacher on synthetic shapes; writes ``out/teacher.pt`` (architecture and
    weights), ``log.csv`` and ``loss.png``. Returns the log rows."""
    w, h = config.size
    if w % 8 or h % 8:
        raise InputError(f"teacher images must be multiples of 8 (got {w}x{h})")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    model = _network(config.arch).train()
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    began = time.perf_counter()
    for step in range(1, config.steps + 1):
        cosine_lr(opt, config.lr, 0.05, step, config.steps, config.seconds,
                  time.perf_counter() - began)  # fmt: skip
        samples = [_sample(rng, config.size) for _ in range(config.batch)]
        x = torch.from_numpy(np.stack([s[0] for s in samples])).float()[:, None] / 255.0
        kmap = torch.from_numpy(np.stack([keypoint_map(s[1], config.size) for s in samples]))
        labels = cell_labels(kmap, generator)
        loss = detector_loss(model(x), labels, torch.ones(labels.shape))
        opt.zero_grad()
        loss.backward()
        opt.step()
        out_of_time = config.seconds is not None and time.perf_counter() - began > config.seconds
        if step % config.log_every == 0 or step in (1, config.steps) or out_of_time:
            row = {"step": step, "seconds": round(time.perf_counter() - began, 2),
                   "loss": loss.item(), "detector": loss.item(), "descriptor": 0.0}  # fmt: skip
            rows.append(row)
            if progress is not None:
                progress(step, row)
        if out_of_time:
            break
    staging = out / ".teacher.pt.part"
    torch.save({"teacher": config.arch, "model": model.state_dict(),
                "train": asdict(config)}, staging)  # fmt: skip
    staging.replace(out / "teacher.pt")
    write_log(out, rows)
    return rows


def load_teacher(path: Path) -> nn.Module:
    """A teacher for homographic adaptation: the MIT ``mg_coco_s2.pth`` or a
    ``teacher.pt`` from :func:`train_teacher`."""
    ckpt = read_checkpoint(path, "teacher checkpoint")
    if not (isinstance(ckpt, dict) and "teacher" in ckpt):
        return load_magicpoint(path, ckpt)
    try:
        model = _network(str(ckpt["teacher"]))
        model.load_state_dict(ckpt["model"])
    except (KeyError, RuntimeError, TypeError) as exc:
        raise InputError(f"{path}: not a teacher checkpoint ({exc})") from None
    return model.eval()
