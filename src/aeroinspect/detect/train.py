"""Training AMCD: SGD with momentum and weight decay, linear warm-up then cosine decay,
an exponential moving average of the weights (validated, kept and exported), seeded; best
and last checkpoints that carry their config and class names; resume; a CSV log and a
loss-curve figure. Validation mAP@0.5 after every epoch picks the best.

The default recipe is the one YOLOv5 and YOLOv8 train with, on AMCD's unchanged network:
multi-positive assignment (with the centre decoded at ``xy_scale`` 2), a CIoU box loss, an
IoU objectness target, three warm-up epochs in which the biases' learning rate falls from
``warmup_bias_lr`` and the momentum rises from ``warmup_momentum``, and mosaic switched off
for the last ``close_mosaic`` epochs (counted from the time budget's rate when there is
one). ``assign="single"`` with ``box_loss="mse"`` is the thesis' own (Eq. 4.2)."""

import copy
import csv
import math
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import torch

from aeroinspect import distributed
from aeroinspect.detect.data import (
    Augment,
    DatasetSpec,
    Sample,
    augment,
    fit_anchors,
    kmeans_anchors,
    letterbox,
    load_sample,
    mosaic,
)
from aeroinspect.detect.evaluate import EvalResult, Evaluator, postprocess
from aeroinspect.detect.loss import LossConfig, amcd_loss, decode
from aeroinspect.detect.model import AMCD, AMCDConfig
from aeroinspect.errors import ConfigError, InputError


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 50
    batch: int = 16
    lr0: float = 0.01
    lr_final: float = 0.01  # × lr0 at the end of the cosine
    momentum: float = 0.937  # the thesis prints 0.9995, almost certainly a typo (SPEC.md §5)
    weight_decay: float = 5e-4
    warmup_epochs: float = 3.0
    warmup_bias_lr: float = 0.1  # the biases' learning rate at the first step
    warmup_momentum: float = 0.8  # the momentum at the first step
    input_size: int = 320
    width: float = 1.0
    seed: int = 0
    threads: int = 2
    augment: Augment = field(default_factory=Augment)
    time_budget_s: float | None = None  # stop after this many seconds of training
    # "default" (SPEC.md's nine), "auto" (k-means on the train boxes at input_size, as
    # YOLOv5's autoanchor does for a new dataset) or nine (w, h) pairs at input_size
    anchors: str | tuple[tuple[float, float], ...] = "default"
    ema: bool = True  # validate and keep the weights' moving average (ModelEMA)
    ema_tau: float = 2000.0  # updates over which its decay ramps up
    assign: str = "multi"  # "multi" (YOLOv5's, xy_scale 2) or "single" (YOLOv3's, the thesis')
    box_loss: str = "ciou"  # "ciou" or "mse" (thesis Eq. 4.2)
    iou_objectness: bool = True  # a positive's objectness target is its box's IoU
    close_mosaic: int = 10  # the last epochs train without mosaic (YOLOv8's default)

    def __post_init__(self) -> None:
        if self.assign not in ("multi", "single") or self.box_loss not in ("ciou", "mse"):
            raise ConfigError(
                f"assign must be multi or single and box_loss ciou or mse, got "
                f"{self.assign!r}, {self.box_loss!r}"
            )

    def loss(self) -> LossConfig:
        return LossConfig(box=self.box_loss, iou_objectness=self.iou_objectness)


class ModelEMA:
    """An exponential moving average of a model's weights and batch-norm statistics, as
    YOLOv5 and YOLOv8 keep one: after ``n`` updates the average takes ``1 − d(n)`` of the
    new weights, ``d(n) = decay · (1 − exp(−n / tau))``, so that it follows the quickly
    changing weights of the first steps and then smooths the noise of SGD's last ones."""

    def __init__(self, model: torch.nn.Module, decay: float = 0.9999, tau: float = 2000.0) -> None:
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, 0

    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1.0 - math.exp(-self.updates / self.tau))
        current = model.state_dict()
        with torch.no_grad():
            for key, value in self.model.state_dict().items():
                if value.dtype.is_floating_point:
                    value.mul_(d).add_(current[key].detach(), alpha=1.0 - d)
                else:  # counters (num_batches_tracked)
                    value.copy_(current[key])


def to_tensor(images: list[np.ndarray]) -> torch.Tensor:
    """BGR uint8 (H, W, 3) list → (B, 3, H, W) float RGB in [0, 1]."""
    arr = np.stack([im[..., ::-1] for im in images]).astype(np.float32) / 255.0
    return torch.from_numpy(arr).permute(0, 3, 1, 2).contiguous()


class Loader:
    """Letterboxed, optionally augmented batches from a list of samples (in memory)."""

    def __init__(self, samples: list[Sample], names: tuple[str, ...], size: int) -> None:
        self.items = []
        for s in samples:
            image, boxes = load_sample(s, names)
            self.items.append(letterbox(image, boxes, size)[:2])
        self.size = size

    def __len__(self) -> int:
        return len(self.items)

    def batches(
        self,
        order: int | list[np.ndarray],
        rng: np.random.Generator | None = None,
        cfg: Augment | None = None,
    ):
        """Batches of ``order``'s index arrays (an int: every sample in turn, that many a
        batch), augmented with ``cfg`` when ``rng`` is given."""
        if isinstance(order, int):
            everything = np.arange(len(self.items))
            order = [everything[i : i + order] for i in range(0, len(everything), order)]
        for indices in order:
            images, targets = [], []
            for i in indices:
                img, boxes = self.items[i]
                if cfg is not None and rng is not None:
                    if cfg.mosaic > 0 and rng.random() < cfg.mosaic:
                        picks = [self.items[j] for j in (i, *rng.integers(0, len(self.items), 3))]
                        img, boxes = mosaic(picks, self.size)
                    img, boxes = augment(img, boxes, cfg, rng)
                images.append(img)
                targets.append(torch.from_numpy(boxes.astype(np.float32)).reshape(-1, 5))
            yield to_tensor(images), targets


def evaluate(
    model: AMCD, loader: Loader, names: tuple[str, ...], batch: int = 16, agnostic: bool = False
) -> EvalResult:
    """AP@0.5 of ``model`` on ``loader``'s samples; ``agnostic``: one class (``names`` has
    one name, every label is it), each box scored by objectness × its best class and NMS
    across classes (a model's boxes scored on a dataset with other labels)."""
    model.eval()
    ev = Evaluator(names)
    with torch.no_grad():
        for images, targets in loader.batches(batch):
            d = decode(model(images), model.config)
            if agnostic:
                d = torch.cat([d[..., :5], d[..., 5:].amax(dim=-1, keepdim=True)], dim=-1)
            ev.update(postprocess(d), targets)
    return ev.result()


def _lr(step: int, total: int, warmup: int, cfg: TrainConfig, elapsed: float = 0.0) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay to ``lr_final`` × lr0 over
    the remaining steps, or, under a time budget, over the remaining time."""
    if step < warmup:
        return cfg.lr0 * (step + 1) / warmup
    progress = (step - warmup) / max(total - warmup, 1)
    if cfg.time_budget_s is not None:
        progress = max(progress, min(elapsed / cfg.time_budget_s, 1.0))
    return cfg.lr0 * (cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * progress)))


def _warm(step: int, warmup: int, lr: float, kind: str, cfg: TrainConfig) -> tuple[float, float]:
    """The learning rate and momentum of a parameter group at ``step``: over the warm-up
    the biases' rate falls linearly from ``warmup_bias_lr`` to the schedule's ``lr`` (which
    the other weights rise to from 0), and the momentum rises from ``warmup_momentum``."""
    if step >= warmup:
        return lr, cfg.momentum
    f = step / warmup
    momentum = cfg.warmup_momentum + f * (cfg.momentum - cfg.warmup_momentum)
    if kind == "bias":
        return cfg.warmup_bias_lr + f * (lr - cfg.warmup_bias_lr), momentum
    return lr, momentum


def _epochs_left(cfg: TrainConfig, epoch: int, elapsed: float, done: int) -> float:
    """Epochs left, counting this one: by ``epochs``, and under a time budget by the rate of
    the epochs this call has run (none yet: the budget is not counted)."""
    left = float(cfg.epochs - epoch)
    if cfg.time_budget_s is not None and done > 0:
        left = min(left, max(cfg.time_budget_s - elapsed, 0.0) / (elapsed / done) + 1)
    return left


def save_checkpoint(
    path: Path,
    model: AMCD,
    optimizer,
    epoch: int,
    best: float,
    train: TrainConfig,
    ema: ModelEMA | None = None,
    random: list | None = None,
) -> None:
    """Weights, config (with the class names), epoch and score; with ``optimizer`` (for
    resuming: last.pt) its state and the moving average's too, without it (best.pt, the
    weights given: the average's when there is one) half the size."""
    settings = {k: v for k, v in asdict(train).items() if k != "augment"}
    state = {"model": model.state_dict(), "config": asdict(model.config), "epoch": epoch,
             "best_map50": best, "train": settings}  # fmt: skip
    if optimizer is not None:
        state["optimizer"] = optimizer.state_dict()
    if ema is not None:
        state["ema"], state["ema_updates"] = ema.model.state_dict(), ema.updates
    if random is not None:
        state["random"] = random
    staging = path.with_name(f".{path.name}.partial")
    torch.save(state, staging)
    staging.replace(path)  # a reader (or a resume after a crash) never sees half a file


def load_model(path: Path) -> AMCD:
    """An AMCD from a checkpoint (weights only; the config and names come with it)."""
    if not path.is_file():
        raise InputError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        cfg = ckpt["config"]
        config = AMCDConfig(
            **{**cfg, "anchors": tuple(map(tuple, cfg["anchors"])), "names": tuple(cfg["names"])}
        )
        model = AMCD(config)
        model.load_state_dict(ckpt["model"])
    except (KeyError, RuntimeError, TypeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: not an AMCD checkpoint ({reason})") from None
    return model.eval()


def model_config(spec: DatasetSpec, cfg: TrainConfig, loader: "Loader | None" = None) -> AMCDConfig:
    """The network's config for a dataset: its classes, and the anchors ``cfg`` asks for
    (``auto`` fits them to ``loader``'s letterboxed boxes when given, so that the train
    images are not read again)."""
    base = AMCDConfig(len(spec.names), cfg.width, cfg.input_size, names=spec.names,
                      xy_scale=2.0 if cfg.assign == "multi" else 1.0)  # fmt: skip
    if cfg.anchors == "default":
        return base
    if cfg.anchors == "auto" and loader is not None:
        boxes = np.vstack([b for _, b in loader.items])
        wh = fit_anchors(boxes[:, 3:5] - boxes[:, 1:3], spec.root, seed=cfg.seed)
    elif cfg.anchors == "auto":
        wh = kmeans_anchors(spec, cfg.input_size, seed=cfg.seed)
    elif isinstance(cfg.anchors, str):
        raise ConfigError(
            f"anchors must be 'default', 'auto' or nine (w, h) pairs, got {cfg.anchors!r}"
        )
    else:
        wh = np.asarray(cfg.anchors, np.float64)
        if wh.shape != (9, 2) or not np.all(np.isfinite(wh)) or np.any(wh <= 0):
            raise ConfigError(f"anchors must be nine positive (w, h) pairs, got {cfg.anchors!r}")
        wh = wh[np.argsort(wh.prod(1), kind="stable")]
    anchors = tuple((round(float(w), 2), round(float(h), 2)) for w, h in wh)
    return replace(base, anchors=anchors, anchor_size=cfg.input_size)


def train(
    spec: DatasetSpec,
    out: Path,
    cfg: TrainConfig = TrainConfig(),
    resume: Path | None = None,
    progress: Callable[[dict], None] | None = None,
    weights: Path | None = None,
) -> dict[str, object]:
    """Train on ``spec``'s train split, validate on its val split (or train when absent);
    write ``best.pt``, ``last.pt``, ``log.csv`` and ``loss.png`` into ``out``.

    ``weights`` fine-tunes a checkpoint: its network (config, anchors and weights; its
    class names must be the dataset's) with a fresh optimiser, schedule and warm-up, as
    Ultralytics trains from a ``.pt``; ``cfg``'s width, input size and anchors are then not
    read. ``resume`` instead continues a run where it stopped.

    In a process group (torchrun, :mod:`aeroinspect.distributed`) each rank trains on its
    share of every epoch (:func:`~aeroinspect.distributed.shard`) with ``cfg.batch``
    images a step, so the step's batch is ``world × batch``; the ranks agree on the
    clock, so the learning rate, the closing of mosaic and a time budget's stop fall on
    the same step everywhere. Rank 0 alone validates, logs, calls ``progress`` and writes
    files. ``last.pt`` keeps every rank's random state: resuming with as many ranks
    continues exactly where the run stopped."""
    ctx = distributed.current()
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(ctx.threads(cfg.threads))
    cv2.setNumThreads(ctx.threads(cfg.threads))  # the augmentation's
    rng = np.random.default_rng((cfg.seed, ctx.rank))  # augmentation: each rank its own
    train_loader = Loader(spec.split("train"), spec.names, cfg.input_size)
    val_loader = None
    if ctx.main:
        val_loader = Loader(spec.splits.get("val", spec.split("train")), spec.names,
                            cfg.input_size)  # fmt: skip
    if weights is not None:
        if resume is not None:
            raise ConfigError("fine-tune (weights) or resume, not both")
        model = load_model(weights).train()
        if tuple(model.config.names) != tuple(spec.names):
            raise InputError(f"{weights}: classes {list(model.config.names)}, the dataset's "
                             f"{list(spec.names)}")  # fmt: skip
        if model.config.input_size != cfg.input_size:
            raise ConfigError(f"{weights}: input {model.config.input_size}, asked "
                              f"{cfg.input_size}")  # fmt: skip
    else:
        model = AMCD(model_config(spec, cfg, train_loader))
    decay, norm, bias = [], [], []
    for name, p in model.named_parameters():
        (bias if name.endswith(".bias") else norm if p.ndim <= 1 else decay).append(p)
    optimizer = torch.optim.SGD(
        [{"params": decay, "weight_decay": cfg.weight_decay, "kind": "weight"},
         {"params": norm, "weight_decay": 0.0, "kind": "weight"},
         {"params": bias, "weight_decay": 0.0, "kind": "bias"}],
        lr=cfg.lr0, momentum=cfg.momentum, nesterov=True,
    )  # fmt: skip
    start_epoch, best = 0, -1.0
    ema = None
    if resume is not None:
        ckpt = _read_resume(resume)
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        start_epoch, best = int(ckpt["epoch"]) + 1, float(ckpt["best_map50"])
        _restore_random(ckpt, rng, ctx)
    if cfg.ema:
        ema = ModelEMA(model, tau=cfg.ema_tau)
        if resume is not None and "ema" in ckpt:
            ema.model.load_state_dict(ckpt["ema"])
            ema.updates = int(ckpt["ema_updates"])
    net = distributed.wrap(model, ctx)
    steps_per_epoch = len(distributed.shard(len(train_loader), ctx, cfg.batch, cfg.seed, 0))
    total = cfg.epochs * steps_per_epoch
    warmup = max(1, int(cfg.warmup_epochs * steps_per_epoch))
    log_path = out / "log.csv"
    rows: list[dict] = []
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
        if resume is not None and log_path.is_file():  # the epochs before, continued
            with log_path.open() as handle:
                rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(handle)]
            rows = [r for r in rows if r["epoch"] < start_epoch]
    loss_config = cfg.loss()
    began = time.perf_counter()
    run = 0  # epochs this call has trained
    row: dict = {}
    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        sums = {"loss": 0.0, "box": 0.0, "obj": 0.0, "cls": 0.0}
        n = 0
        elapsed = distributed.agree_max(time.perf_counter() - began)
        aug = cfg.augment
        if aug.mosaic > 0 and _epochs_left(cfg, epoch, elapsed, run) <= cfg.close_mosaic:
            aug = replace(aug, mosaic=0.0)
        order = distributed.shard(len(train_loader), ctx, cfg.batch, cfg.seed, epoch)
        for i, (images, targets) in enumerate(train_loader.batches(order, rng, aug)):
            step = epoch * steps_per_epoch + i
            clock = time.perf_counter() - began
            if cfg.time_budget_s is not None and ctx.distributed:
                clock = distributed.agree_max(clock)
            lr = _lr(step, total, warmup, cfg, clock)
            for group in optimizer.param_groups:
                group["lr"], group["momentum"] = _warm(step, warmup, lr, group["kind"], cfg)
            loss, parts = amcd_loss(net(images), targets, model.config, loss_config)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimizer.step()
            if ema is not None:
                ema.update(model)
            sums["loss"] += float(loss.detach())
            for k, v in parts.items():
                sums[k] += v
            n += 1
        run += 1
        means = distributed.mean_over_ranks([v / max(n, 1) for v in sums.values()])
        if ctx.distributed:
            distributed.check_in_step(model)
        states = distributed.gather(_random_state(rng))
        if ctx.main:
            kept = model if ema is None else ema.model
            result = evaluate(kept, val_loader, spec.names)
            row = {"epoch": epoch, **dict(zip(sums, means, strict=True)),
                   "val_map50": result.map50, "lr": optimizer.param_groups[0]["lr"],
                   "mosaic": aug.mosaic, "seconds": time.perf_counter() - began}  # fmt: skip
            rows.append(row)
            _write_log(rows, log_path)  # every epoch: a run stopped early keeps its log
            save_checkpoint(out / "last.pt", model, optimizer, epoch, max(best, result.map50),
                            cfg, ema, states)  # fmt: skip
            if result.map50 > best:
                best = result.map50
                save_checkpoint(out / "best.pt", kept, None, epoch, best, cfg)
            if progress is not None:
                progress(row)
        over = cfg.time_budget_s is not None and time.perf_counter() - began > cfg.time_budget_s
        if distributed.agree_max(float(over)) > 0:  # one rank out of time: all stop here
            break
    if run == 0:
        raise ConfigError(f"{resume}: already trained for {cfg.epochs} epochs; ask for more")
    if ctx.main:
        _loss_figure(rows, out / "loss.png")
    best = float(distributed.gather(best)[0])
    return {
        "epochs": run,  # this call's
        "best_map50": best,
        "final": row,  # rank 0's (the others': empty)
        "seconds": time.perf_counter() - began,
        "world": ctx.world,
        "steps_per_epoch": steps_per_epoch,
        "weights": distributed.digest(model),
    }


def _random_state(rng: np.random.Generator) -> dict:
    """This rank's random state, as ``last.pt`` keeps it (plain numbers: weights-only)."""
    return {"numpy": distributed.random_state(rng), "torch": torch.get_rng_state()}


def _restore_random(ckpt: dict, rng: np.random.Generator, ctx: distributed.Context) -> None:
    """Continue this rank's random streams from ``ckpt`` (a checkpoint of an older
    version, or of a run with another number of ranks, keeps the fresh ones)."""
    states = ckpt.get("random")
    if not states or len(states) != ctx.world:
        return
    mine = states[ctx.rank]
    distributed.set_random_state(rng, mine["numpy"])
    torch.set_rng_state(mine["torch"])


def _read_resume(path: Path) -> dict:
    if not path.is_file():
        raise InputError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise InputError(f"{path}: not an AMCD checkpoint ({exc})") from None
    if not isinstance(ckpt, dict) or not {"model", "optimizer", "epoch"} <= set(ckpt):
        raise InputError(f"{path}: not a last.pt to resume from (no optimizer state)")
    return ckpt


def _write_log(rows: list[dict], path: Path) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    with tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


def _loss_figure(rows: list[dict], path: Path) -> None:
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.5))
    epochs = [r["epoch"] for r in rows]
    for key in ("loss", "box", "obj", "cls"):
        a.plot(epochs, [r[key] for r in rows], label=key)
    a.set_xlabel("epoch")
    a.set_title("training loss")
    a.legend()
    b.plot(epochs, [r["val_map50"] for r in rows], "C3")
    b.set_xlabel("epoch")
    b.set_title("validation mAP@0.5")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
