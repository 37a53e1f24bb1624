"""Training the lightweight network on pseudo ground truth (SPEC §4): image pairs under
random homographies with photometric augmentation, the cell-wise cross-entropy detector
loss on both images (Eq. 6.7) and the descriptor hinge loss over cell correspondences
(Eq. 6.8–6.9) or, as an option, a sparse contrastive loss at the keypoints, joined as in
Eq. 6.10; Adam with a cosine decay on random crops of the labelled 240×320 images (see
:class:`TrainConfig` for where and why this departs from SuperPoint's recipe)."""

import csv
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional

from aeroinspect import distributed
from aeroinspect.errors import InputError
from aeroinspect.features.learned.extract import sample_map
from aeroinspect.features.learned.homography import (
    inside,
    random_homography,
    warp_image,
    warp_points,
)
from aeroinspect.features.learned.model import LightConfig, LightKeypointNet, read_checkpoint

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Margins and positive weight as in SuperPoint: positive margin ``m_p``, negative
    margin ``m_n``, positive weight ``lambda_d``.

    ``desc_weight`` weights the descriptor term, which is the mean over all
    (cell, partner cell) pairs (the 1/(Hc·Wc)² of SuperPoint's Eq. 6.9). SuperPoint's
    1e-4 on that mean leaves the descriptor head untrained within a CPU budget: in a
    1500 s run at 1e-4 (on the per-cell sum, 1200× larger at 240×320), the homography
    accuracy at 3 px was 0.02. The default, 1, puts the two terms on one footing; 1e-4 is one option
    away.

    ``crop`` (H, W): each pair is made from a random crop of the labelled image (None: the
    whole image). A 128×160 crop is about 5× cheaper per step than 240×320, at the same
    pixel scale; the network is fully convolutional and runs on 240×320 afterwards.
    ``lr`` decays by a cosine to ``lr × lr_floor`` over the run (``steps`` or ``seconds``,
    whichever ends first). ``seconds``: a wall-clock budget (None: run all ``steps``).

    ``desc_loss``: ``"hinge"`` is Eq. 6.8–6.9 (SPEC's form, the default). ``"nce"`` is a
    departure, offered because the dense hinge converges too slowly on a CPU (3556 steps
    left nearest-neighbour matching correct for 1–9 % of keypoints and the homography
    accuracy at 3 px at 0): the descriptors of image a's pseudo ground-truth keypoints
    and of their warped positions in b are sampled exactly as extraction samples them,
    and each must pick its partner among the others by a softmax at ``temperature``
    (InfoNCE, both directions; partners closer than ``nce_radius`` px to the true one are
    not counted as negatives). At most ``nce_points`` keypoints per pair.

    ``darkest``: the lowest gain of the darkening augmentation (see :func:`photometric`).
    The default, 0.03, reaches the dimmest frames of the vessel; the networks shipped
    before stage 3 (README) trained with 0.15.

    ``distill_weight``: the weight of the soft detector term (:func:`distill_loss`), used
    when :func:`train` is given the teacher's heatmaps: besides the hard pseudo labels,
    the network learns the teacher's whole 65-bin distribution per cell, so it inherits
    the teacher's ordering of weak corners and not only which cells hold the strongest."""

    steps: int = 2000
    batch: int = 8
    lr: float = 1e-4
    m_p: float = 1.0
    m_n: float = 0.2
    lambda_d: float = 250.0
    desc_weight: float = 1.0
    desc_loss: str = "hinge"
    temperature: float = 0.1
    nce_radius: float = 4.0
    nce_points: int = 128
    crop: tuple[int, int] | None = (128, 160)
    lr_floor: float = 0.05
    seconds: float | None = None
    seed: int = 0
    darkest: float = 0.03
    distill_weight: float = 1.0
    log_every: int = 10
    save_every: int = 500


def keypoint_map(xy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` float32 with 1 at each (rounded) keypoint."""
    w, h = size
    out = np.zeros((h, w), np.float32)
    p = np.rint(xy).astype(int)
    ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    out[p[ok, 1], p[ok, 0]] = 1.0
    return out


def cell_labels(kmap: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """``(B, H, W)`` keypoint maps → ``(B, H/8, W/8)`` class per cell: the index (0–63) of
    one of its keypoints chosen at random, or 64 ("no keypoint")."""
    cells = functional.pixel_unshuffle(kmap[:, None], 8) * 2.0
    dust = torch.ones_like(cells[:, :1])
    noise = torch.rand(cells.shape[0], 65, *cells.shape[2:], generator=generator) * 0.1
    return (torch.cat([cells, dust], 1) + noise).argmax(1)


def detector_loss(semi: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Eq. 6.7: cross-entropy over the 65 bins, averaged over the ``valid`` cells."""
    ce = functional.cross_entropy(semi, labels, reduction="none")
    return (ce * valid).sum() / valid.sum().clamp(min=1)


def soft_cell_targets(heat: torch.Tensor) -> torch.Tensor:
    """``(B, H, W)`` keypoint probabilities (a teacher's :func:`heatmap`, cropped or
    warped) → ``(B, 65, H/8, W/8)`` distributions: the 64 pixel probabilities of each cell
    and the rest, at least 0, in the "no keypoint" bin, normalised to sum to 1. For an
    unwarped heatmap on the teacher's own cell grid this is the teacher's softmax."""
    cells = functional.pixel_unshuffle(heat[:, None].clamp(min=0), 8)
    dust = (1 - cells.sum(1, keepdim=True)).clamp(min=0)
    q = torch.cat([cells, dust], 1)
    return q / q.sum(1, keepdim=True).clamp(min=1e-8)


def distill_loss(semi: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """KL divergence from the ``target`` distributions (:func:`soft_cell_targets`) to the
    network's softmax, per cell, averaged over the ``valid`` cells (0 when they match)."""
    kl = functional.kl_div(functional.log_softmax(semi, 1), target, reduction="none").sum(1)
    return (kl * valid).sum() / valid.sum().clamp(min=1)


def descriptor_loss(
    da: torch.Tensor, db: torch.Tensor, H: torch.Tensor, valid_b: torch.Tensor, c: TrainConfig
) -> torch.Tensor:
    """Eq. 6.8–6.9 for a batch: ``da, db (B, D, Hc, Wc)``, ``H (B, 3, 3)`` mapping image a
    into b, ``valid_b (B, Hc, Wc)``. Cells correspond when a's centre warped by ``H`` lands
    within 8 px of b's centre; hinge with margins m_p, m_n, positives weighted λ_d;
    averaged over the pairs of every cell of a with every valid cell of b."""
    b, d, hc, wc = da.shape
    ys, xs = torch.meshgrid(torch.arange(hc), torch.arange(wc), indexing="ij")
    centres = torch.stack([xs, ys], -1).reshape(-1, 2).float() * 8 + 3.5
    ones = torch.ones(len(centres), 1)
    warped = torch.cat([centres, ones], 1) @ H.transpose(1, 2)
    warped = warped[..., :2] / warped[..., 2:3]
    s = (torch.cdist(warped, centres[None].expand(b, -1, -1)) <= 8.0).float()
    a = functional.normalize(da.reshape(b, d, -1), dim=1)
    bb = functional.normalize(db.reshape(b, d, -1), dim=1)
    dot = a.transpose(1, 2) @ bb
    loss = c.lambda_d * s * (c.m_p - dot).clamp(min=0) + (1 - s) * (dot - c.m_n).clamp(min=0)
    mask = valid_b.reshape(b, 1, -1).float()
    return (loss * mask).sum() / (mask.sum() * hc * wc).clamp(min=1)


def contrastive_loss(
    da: torch.Tensor,
    db: torch.Tensor,
    points: list[np.ndarray],
    H: torch.Tensor,
    c: TrainConfig,
    generator: torch.Generator,
) -> torch.Tensor:
    """The ``"nce"`` descriptor loss (see :class:`TrainConfig`): ``da, db (B, D, Hc, Wc)``,
    ``points`` the keypoints of each image a, ``H (B, 3, 3)`` mapping a into b. Pairs
    with fewer than two keypoints landing inside b add nothing."""
    h, w = da.shape[2] * 8, da.shape[3] * 8
    losses = []
    for i, xy in enumerate(points):
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        warped = warp_points(xy, H[i].double().numpy())
        keep = inside(warped, (w, h))
        xa = torch.from_numpy(xy[keep]).float()
        xb = torch.from_numpy(warped[keep]).float()
        if len(xa) > c.nce_points:
            pick = torch.randperm(len(xa), generator=generator)[: c.nce_points]
            xa, xb = xa[pick], xb[pick]
        if len(xa) < 2:
            continue
        fa = sample_map(da[i : i + 1], xa[None])[0]
        fb = sample_map(db[i : i + 1], xb[None])[0]
        logits = fa @ fb.T / c.temperature
        target = torch.arange(len(xa))
        eye = torch.eye(len(xa), dtype=torch.bool)
        near_b = (torch.cdist(xb, xb) < c.nce_radius) & ~eye
        near_a = (torch.cdist(xa, xa) < c.nce_radius) & ~eye
        ab = functional.cross_entropy(logits.masked_fill(near_b, -torch.inf), target)
        ba = functional.cross_entropy(logits.T.masked_fill(near_a, -torch.inf), target)
        losses.append((ab + ba) / 2)
    if not losses:
        return da.sum() * 0.0
    return torch.stack(losses).mean()


def photometric(
    image: np.ndarray, rng: np.random.Generator, darkest: float = TrainConfig.darkest
) -> np.ndarray:
    """Random contrast, darkening, motion blur and noise (each often, not always). The
    darkening gain is log-uniform in [``darkest``, 1]; at 0.03 the network sees frames as
    dark as the dimmest the vessel camera gives (a mean grey of a few levels), quantised
    to whole grey levels as a camera would."""
    x = image.astype(np.float32)
    if rng.random() < 0.7:
        x = (x - x.mean()) * rng.uniform(0.5, 1.5) + x.mean()
    if rng.random() < 0.5:
        x = np.rint(x * np.exp(rng.uniform(np.log(darkest), 0.0)))
    if rng.random() < 0.5:
        k = int(rng.choice([3, 5, 7]))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2] = 1.0 / k
        R = cv2.getRotationMatrix2D((k / 2 - 0.5, k / 2 - 0.5), rng.uniform(0, 180), 1.0)
        kernel = cv2.warpAffine(kernel, R, (k, k))
        x = cv2.filter2D(x, -1, kernel / max(kernel.sum(), 1e-6))
    if rng.random() < 0.5:
        x += rng.normal(0, rng.uniform(0, 8), x.shape)
    return np.clip(x, 0, 255).astype(np.uint8)


def make_pair(
    image: np.ndarray,
    xy: np.ndarray,
    rng: np.random.Generator,
    darkest: float,
    heat: np.ndarray | None = None,
):
    """One training pair: (image a, keypoints a, image b = a warped, keypoints b, H, the
    valid mask of b, the teacher's heatmaps of a and b or None). The heatmap of b is a's
    warped by the same ``H``: the target is covariant with the warp by construction."""
    h, w = image.shape
    H = random_homography(rng, (w, h))
    b = warp_image(image, H)
    valid = warp_image(np.ones((h, w), np.float32), H, (w, h)) > 0.999
    xyb = warp_points(xy, H)
    xyb = xyb[inside(xyb, (w, h))]
    heats = None if heat is None else (heat, warp_image(heat, H))
    a_img, b_img = photometric(image, rng, darkest), photometric(b, rng, darkest)
    return a_img, xy, b_img, xyb, H, valid, heats


def cosine_lr(
    opt: torch.optim.Optimizer,
    base: float,
    floor: float,
    step: int,
    steps: int,
    seconds: float | None,
    elapsed: float,
) -> float:
    """Set and return the learning rate at ``step`` of ``steps`` (or ``elapsed`` of
    ``seconds``, whichever is further on): a cosine from ``base`` to ``base × floor``."""
    done = step / steps if seconds is None else max(step / steps, elapsed / seconds)
    lr = float(base * (floor + (1 - floor) * 0.5 * (1 + np.cos(np.pi * min(done, 1.0)))))
    for group in opt.param_groups:
        group["lr"] = lr
    return lr


def random_crop(
    image: np.ndarray,
    xy: np.ndarray,
    size: tuple[int, int] | None,
    rng,
    heat: np.ndarray | None = None,
):
    """A random ``size`` (H, W) window of ``image``, the keypoints inside it, shifted, and
    the same window of ``heat`` (None stays None)."""
    if size is None:
        return image, xy, heat
    h, w = size
    y0 = int(rng.integers(0, image.shape[0] - h + 1))
    x0 = int(rng.integers(0, image.shape[1] - w + 1))
    shifted = xy - (x0, y0)
    keep = (shifted[:, 0] > -0.5) & (shifted[:, 0] < w - 0.5)
    keep &= (shifted[:, 1] > -0.5) & (shifted[:, 1] < h - 0.5)
    window = (slice(y0, y0 + h), slice(x0, x0 + w))
    return image[window], shifted[keep], None if heat is None else heat[window]


def _batch(indices, images, labels, heats, rng, generator, c: TrainConfig):
    pairs = []
    for i in indices:
        im, xy, heat = random_crop(images[i], labels[i], c.crop, rng,
                                   None if heats is None else heats[i])  # fmt: skip
        pairs.append(make_pair(im, xy, rng, c.darkest, heat))
    h, w = pairs[0][0].shape

    def tensor(arrs):
        return torch.from_numpy(np.stack(arrs)).float()

    ia = tensor([p[0] for p in pairs])[:, None] / 255.0
    ib = tensor([p[2] for p in pairs])[:, None] / 255.0
    la = cell_labels(tensor([keypoint_map(p[1], (w, h)) for p in pairs]), generator)
    lb = cell_labels(tensor([keypoint_map(p[3], (w, h)) for p in pairs]), generator)
    valid = tensor([p[5] for p in pairs])
    valid_cells = functional.max_pool2d(-valid[:, None], 8)[:, 0] * -1  # all pixels valid
    H = tensor([p[4] for p in pairs])
    soft = None
    if heats is not None:
        soft = tuple(soft_cell_targets(tensor([p[6][k] for p in pairs])) for k in (0, 1))
    return ia, ib, la, lb, valid_cells, H, [p[1] for p in pairs], soft


def check_training(
    images: list[np.ndarray],
    labels: list[np.ndarray],
    config: TrainConfig,
    heats: list[np.ndarray] | None = None,
) -> None:
    """Raise :class:`InputError` for training input :func:`train` cannot use (called by
    it, and by the CLI before it spends minutes on the teacher's heatmaps)."""
    if not images or len(images) != len(labels):
        raise InputError("training needs images, each with its keypoints")
    if heats is not None and (
        len(heats) != len(images)
        or any(h.shape != im.shape for h, im in zip(heats, images, strict=False))
    ):
        raise InputError("training needs one teacher heatmap per image, of the image's size")
    shape = images[0].shape
    if any(im.shape != shape for im in images) or shape[0] % 8 or shape[1] % 8:
        raise InputError(f"training images must share one size, multiples of 8 (got {shape})")
    if config.save_every < 1 or config.log_every < 1:
        raise InputError("save_every and log_every must be at least 1")
    if config.desc_loss not in ("hinge", "nce"):
        raise InputError(f"desc_loss {config.desc_loss!r}: expected 'hinge' or 'nce'")
    if config.temperature <= 0 or config.nce_points < 2:
        raise InputError("temperature must be > 0 and nce_points at least 2")
    if not 0 < config.darkest <= 1:
        raise InputError(f"darkest {config.darkest}: expected a gain in (0, 1]")
    if config.distill_weight < 0:
        raise InputError(f"distill_weight {config.distill_weight}: expected at least 0")
    crop = config.crop
    if crop is not None and (
        crop[0] % 8 or crop[1] % 8 or crop[0] > shape[0] or crop[1] > shape[1]
    ):
        raise InputError(
            f"crop {crop[1]}x{crop[0]} must be multiples of 8 within the {shape[1]}x{shape[0]}"
            " images"
        )


def train(
    images: list[np.ndarray],
    labels: list[np.ndarray],
    out: Path,
    config: TrainConfig = TrainConfig(),
    model_config: LightConfig = LightConfig(),
    progress: Callable[[int, dict], None] | None = None,
    init: Path | None = None,
    heats: list[np.ndarray] | None = None,
    resume: Path | None = None,
) -> list[dict]:
    """Train on grey uint8 images (all one size, multiples of 8) with their pseudo ground
    truth keypoints; writes ``out/last.pt`` (weights, config, and the optimiser's and the
    random streams' state for ``resume``), ``log.csv`` and ``loss.png``. ``init``: a
    ``last.pt`` whose weights to start from (its network shape replaces
    ``model_config``; a fresh optimiser). ``resume``: a ``last.pt`` of this run to go on
    from, exactly where it stopped. ``heats``: the teacher's heatmap of each image
    (:func:`~aeroinspect.features.learned.adaptation.teacher_heatmap`), which adds the
    soft detector term at ``config.distill_weight``. Returns the log rows.

    The images are taken in epochs, each image once an epoch in a shuffled order. In a
    process group (torchrun) each rank takes its share of every epoch
    (:func:`~aeroinspect.distributed.shard`), ``config.batch`` pairs a step, the ranks
    agree on the clock (one out of time: all stop at that step), and rank 0 alone writes
    files and calls ``progress``."""
    check_training(images, labels, config, heats)
    ctx = distributed.current()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng((config.seed, ctx.rank))
    generator = torch.Generator().manual_seed(config.seed * 1000 + ctx.rank)
    if init is not None and resume is not None:
        raise InputError("give init or resume, not both")
    start = 0
    rows: list[dict] = []
    if init is None and resume is None:
        model = LightKeypointNet(model_config).train()
    else:
        model = load_keypoint_model(init or resume).train()
        model_config = model.config
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    if resume is not None:
        start, rows = _restore(resume, opt, rng, generator, ctx)
        if start >= config.steps:
            raise InputError(f"{resume}: already trained for {start} steps; ask for more")
    net = distributed.wrap(model, ctx)
    per_epoch = len(distributed.shard(len(images), ctx, config.batch, config.seed, 0))
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
    epoch, order = -1, []
    began = time.perf_counter()
    for step in range(start + 1, config.steps + 1):
        elapsed = time.perf_counter() - began
        if config.seconds is not None and ctx.distributed:
            elapsed = distributed.agree_max(elapsed)
        lr = cosine_lr(opt, config.lr, config.lr_floor, step, config.steps, config.seconds,
                       elapsed)  # fmt: skip
        if (step - 1) // per_epoch != epoch:
            epoch = (step - 1) // per_epoch
            order = distributed.shard(len(images), ctx, config.batch, config.seed, epoch)
        indices = order[(step - 1) % per_epoch]
        ia, ib, la, lb, valid_b, H, pts, soft = _batch(indices, images, labels, heats, rng,
                                                       generator, config)  # fmt: skip
        semi, desc = net(torch.cat([ia, ib]))  # one forward: DDP reduces once a step
        semi_a, semi_b = semi.chunk(2)
        desc_a, desc_b = desc.chunk(2)
        every = torch.ones_like(valid_b)
        det = detector_loss(semi_a, la, every) + detector_loss(semi_b, lb, valid_b)
        if config.desc_loss == "nce":
            desc_term = contrastive_loss(desc_a, desc_b, pts, H, config, generator)
        else:
            desc_term = descriptor_loss(desc_a, desc_b, H, valid_b, config)
        loss = det + config.desc_weight * desc_term
        kl = None
        if soft is not None:
            kl = distill_loss(semi_a, soft[0], every) + distill_loss(semi_b, soft[1], valid_b)
            loss = loss + config.distill_weight * kl
        opt.zero_grad()
        loss.backward()
        opt.step()
        over = config.seconds is not None and time.perf_counter() - began > config.seconds
        out_of_time = distributed.agree_max(float(over)) > 0 if ctx.distributed else over
        if step % config.log_every == 0 or step in (1, config.steps) or out_of_time:
            values = [loss.item(), det.item(), desc_term.item()]
            values = distributed.mean_over_ranks([*values, 0.0 if kl is None else kl.item()])
            row = {
                "step": step,
                "seconds": round(time.perf_counter() - began, 2),
                "loss": values[0],
                "detector": values[1],
                "descriptor": values[2],
                "lr": lr,
            }
            if kl is not None:
                row["distill"] = values[3]
            rows.append(row)
            if progress is not None and ctx.main:
                progress(step, row)
        if out_of_time:
            break
        if step % config.save_every == 0:
            _save(out, model, model_config, config, rows, opt, step, rng, generator, ctx)
    _save(out, model, model_config, config, rows, opt, step, rng, generator, ctx)
    return rows


def _restore(path: Path, opt, rng, generator, ctx) -> tuple[int, list[dict]]:
    """The step a ``last.pt`` was saved at and its log rows; the optimiser's state and, when
    it was written by as many ranks as there are now, this rank's random streams."""
    ckpt = read_checkpoint(path, "keypoint checkpoint")
    if "optimizer" not in ckpt or "step" not in ckpt:
        raise InputError(f"{path}: no optimiser state to resume from (written before resume)")
    opt.load_state_dict(ckpt["optimizer"])
    states = ckpt.get("random") or []
    if len(states) == ctx.world:
        mine = states[ctx.rank]
        distributed.set_random_state(rng, mine["numpy"])
        generator.set_state(mine["generator"])
        torch.set_rng_state(mine["torch"])
    rows = [dict(r) for r in ckpt.get("rows", [])]
    return int(ckpt["step"]), rows


def _random_state(rng: np.random.Generator, generator: torch.Generator) -> dict:
    return {"numpy": distributed.random_state(rng), "generator": generator.get_state(),
            "torch": torch.get_rng_state()}  # fmt: skip


def _save(out: Path, model, model_config: LightConfig, config: TrainConfig, rows, opt, step,
          rng, generator, ctx) -> None:  # fmt: skip
    """``last.pt``, the log and the loss curve (rank 0; every rank gives its random state)."""
    if ctx.distributed:
        distributed.check_in_step(model)
    states = distributed.gather(_random_state(rng, generator))
    if not ctx.main:
        return
    payload = {"model": model.state_dict(), "config": asdict(model_config),
               "train": asdict(config), "optimizer": opt.state_dict(), "step": step,
               "random": states,
               "rows": [{k: v if isinstance(v, int) else float(v) for k, v in r.items()}
                        for r in rows]}  # fmt: skip
    write_checkpoint(out, payload, rows)


def write_checkpoint(out: Path, payload: dict, rows: list[dict]) -> None:
    """``out/last.pt`` (written beside and renamed, so a reader never sees half a file),
    then, if there are ``rows``, ``log.csv`` and ``loss.png``."""
    staging = out / ".last.pt.part"
    torch.save(payload, staging)
    staging.replace(out / "last.pt")
    if rows:
        write_log(out, rows)


def write_log(out: Path, rows: list[dict]) -> None:
    fields = list(dict.fromkeys(k for r in rows for k in r))  # rows may add keys
    with (out / "log.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    steps = [r["step"] for r in rows]
    for key in ("loss", "detector", "descriptor", "distill"):  # lr is in log.csv
        if key not in rows[0]:
            continue
        ax.plot(steps, [r[key] for r in rows], label=key)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "loss.png", dpi=100)
    plt.close(fig)


def load_keypoint_model(path: Path) -> LightKeypointNet:
    """A trained network from ``last.pt`` (weights only)."""
    ckpt = read_checkpoint(path, "keypoint checkpoint")
    try:
        cfg = ckpt["config"]
        model = LightKeypointNet(LightConfig(**{**cfg, "widths": tuple(cfg["widths"])}))
        model.load_state_dict(ckpt["model"])
    except (KeyError, RuntimeError, TypeError) as exc:
        raise InputError(f"{path}: not a keypoint checkpoint ({exc})") from None
    return model.eval()
