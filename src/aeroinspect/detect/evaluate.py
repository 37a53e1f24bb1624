"""Detection evaluation: per-class AP@0.5 and mAP@0.5 with torchmetrics (pycocotools
backend), precision–recall curves, and post-processing (confidence filter + NMS)."""

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch
from torchmetrics.detection import MeanAveragePrecision
from torchvision.ops import batched_nms


def postprocess(
    decoded: torch.Tensor, conf: float = 0.001, iou: float = 0.6, max_det: int = 300
) -> list[torch.Tensor]:
    """Per image ``(n, 6)`` rows (x1, y1, x2, y2, score, class) after NMS; ``decoded`` is
    ``(B, N, 5 + C)`` (boxes, objectness, class probabilities)."""
    out = []
    for d in decoded:
        scores_all = d[:, 4:5] * d[:, 5:]
        score, cls = scores_all.max(dim=1)
        keep = score > conf
        boxes, score, cls = d[keep, :4], score[keep], cls[keep]
        if len(boxes) > 3000:
            top = score.topk(3000).indices
            boxes, score, cls = boxes[top], score[top], cls[top]
        idx = batched_nms(boxes, score, cls, iou)[:max_det]
        out.append(torch.cat([boxes[idx], score[idx, None], cls[idx, None].float()], 1))
    return out


@dataclass
class EvalResult:
    map50: float
    per_class: dict[str, float]
    precision: np.ndarray | None  # (101, K) at IoU 0.5: precision at recall 0, 0.01, …, 1
    curve_names: list[str]  # the class of each precision column
    images: int
    boxes: int
    by_size: dict[str, float] = field(default_factory=dict)  # COCO's areas: < 32², < 96², more


class Evaluator:
    """Accumulates predictions and ground truth; :meth:`result` computes the metrics
    (COCO's 100 detections per image at most: more are dropped, strongest kept). A
    ground-truth box flagged ``ignore`` is a COCO crowd region (KITTI's DontCare): missing
    it costs nothing and a detection on it is neither right nor wrong."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.metric = MeanAveragePrecision(
            box_format="xyxy", iou_thresholds=[0.5], class_metrics=True, backend="pycocotools",
            extended_summary=True,
            sync_on_compute=False,  # one process scores (in DDP, rank 0 alone validates)
        )  # fmt: skip
        self.images = 0
        self.boxes = 0

    def update(
        self,
        predictions: list[torch.Tensor],
        targets: list[torch.Tensor],
        ignore: list[torch.Tensor] | None = None,
    ) -> None:
        """``predictions`` ``(n, 6)`` rows (x1, y1, x2, y2, score, class) and ``targets``
        ``(m, 5)`` (class, x1, y1, x2, y2) per image; ``ignore`` per image ``(m,)`` bools."""
        predictions = [p[p[:, 4].argsort(descending=True)[:100]] for p in predictions]
        preds = [
            {"boxes": p[:, :4], "scores": p[:, 4], "labels": p[:, 5].long()} for p in predictions
        ]
        gts = [{"boxes": t[:, 1:5], "labels": t[:, 0].long()} for t in targets]
        if ignore is not None:
            for g, flags in zip(gts, ignore, strict=True):
                g["iscrowd"] = flags.long()
        self.metric.update(preds, gts)
        self.images += len(targets)
        self.boxes += sum(len(t) for t in targets)

    def result(self) -> EvalResult:
        r = self.metric.compute()
        per_class = {}
        classes = r["classes"].view(-1).tolist()
        aps = r["map_per_class"].view(-1).tolist()
        for c, ap in zip(classes, aps, strict=True):
            per_class[self.names[int(c)]] = float(ap)
        precision = r.get("precision")
        prec = None
        if precision is not None and precision.numel():
            prec = precision[
                0, :, :, 0, -1
            ].numpy()  # IoU 0.5, all recalls, classes, area all, max dets
        curve_names = [self.names[int(c)] for c in classes]
        # AP@0.5 of the boxes under 32² px, 32²–96² and above (COCO's areas; −1: none there)
        by_size = {k: float(r[f"map_{k}"]) for k in ("small", "medium", "large")}
        return EvalResult(float(r["map_50"]), per_class, prec, curve_names, self.images,
                          self.boxes, by_size)  # fmt: skip


def pr_figure(result: EvalResult, path: Path) -> None:
    """Precision–recall curves per class at IoU 0.5."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    recall = np.linspace(0, 1, 101)
    if result.precision is not None:
        for k, name in enumerate(result.curve_names):
            p = result.precision[:, k]
            ok = p >= 0  # −1: no detection reaches that recall
            ax.plot(recall[ok], p[ok], label=f"{name} AP {result.per_class.get(name, 0.0):.3f}")
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_title(f"PR @ IoU 0.5, mAP {result.map50:.3f}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
