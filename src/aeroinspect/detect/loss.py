"""The AMCD loss (thesis Eq. 4.2 with the focal modulation of Eq. 4.1), target assignment
and decoding.

Targets: each ground-truth box goes to the anchor (of all nine) whose shape overlaps it
most (IoU of widths and heights), at that anchor's scale, in the cell holding its centre.
Loss, summed over the batch and divided by the batch size:

- box centre: squared error of sigmoid(tx, ty) against the offset in the cell;
- box size: squared error of (tw, th) against log(w / anchor_w, h / anchor_h);
  both weighted by (2 − w·h), w and h normalised to the image (small boxes count more);
- objectness and classes: binary cross-entropy with the standard focal modulation
  FL = −α_t (1 − p_t)^γ log p_t (α = 0.5, γ = 2; p_t = p for positives, 1 − p for
  negatives; SPEC.md §5). Negatives whose decoded box already overlaps a ground truth by
  more than ``ignore_iou`` are left out of the objectness term (YOLOv3's rule).
"""

from dataclasses import dataclass

import torch
from torch.nn import functional
from torchvision.ops import box_iou

from aeroinspect.detect.model import STRIDES, AMCDConfig


@dataclass(frozen=True)
class LossConfig:
    alpha: float = 0.5
    gamma: float = 2.0
    ignore_iou: float = 0.5
    box_weight: float = 1.0
    obj_weight: float = 1.0
    cls_weight: float = 1.0


def focal_bce(
    logits: torch.Tensor, target: torch.Tensor, alpha: float, gamma: float
) -> torch.Tensor:
    """Element-wise focal binary cross-entropy (standard form)."""
    p = torch.sigmoid(logits)
    ce = functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p_t = p * target + (1 - p) * (1 - target)
    alpha_t = alpha * target + (1 - alpha) * (1 - target)
    return alpha_t * (1 - p_t) ** gamma * ce


@dataclass
class Targets:
    """Per scale: indices (image, anchor, gy, gx) of the positives, their box targets
    (tx, ty in the cell; log w, h ratios), box weights and class indices."""

    index: list[tuple[torch.Tensor, ...]]
    box: list[torch.Tensor]
    weight: list[torch.Tensor]
    cls: list[torch.Tensor]


def assign(
    targets: list[torch.Tensor], config: AMCDConfig, shapes: list[tuple[int, int]]
) -> Targets:
    """``targets``: per image ``(n, 5)`` rows (class, x1, y1, x2, y2) in input pixels;
    ``shapes``: (H, W) of each output grid."""
    anchors = config.scaled_anchors().view(9, 2)
    size = float(config.input_size)
    out = Targets([], [], [], [])
    per_scale: list[list[tuple]] = [[] for _ in STRIDES]
    for b, t in enumerate(targets):
        if len(t) == 0:
            continue
        wh = (t[:, 3:5] - t[:, 1:3]).clamp(min=1e-3)
        centre = (t[:, 1:3] + t[:, 3:5]) / 2
        inter = torch.min(wh[:, None], anchors[None]).prod(-1)
        iou = inter / (wh.prod(-1)[:, None] + anchors.prod(-1)[None] - inter)
        best = iou.argmax(dim=1)
        for i in range(len(t)):
            k = int(best[i])
            s, a = k // 3, k % 3
            stride = STRIDES[s]
            h, w = shapes[s]
            g = centre[i] / stride
            gx, gy = int(g[0].clamp(0, w - 1)), int(g[1].clamp(0, h - 1))
            box = torch.cat(
                [g - torch.tensor([gx, gy], dtype=g.dtype), torch.log(wh[i] / anchors[k])]
            )
            weight = 2.0 - float(wh[i, 0] * wh[i, 1]) / (size * size)
            per_scale[s].append((b, a, gy, gx, box, weight, int(t[i, 0])))
    for rows in per_scale:
        if rows:
            b, a, gy, gx, box, weight, cls = zip(*rows, strict=True)
            out.index.append(tuple(torch.tensor(v) for v in (b, a, gy, gx)))
            out.box.append(torch.stack(box))
            out.weight.append(torch.tensor(weight))
            out.cls.append(torch.tensor(cls))
        else:
            empty = torch.zeros(0, dtype=torch.long)
            out.index.append((empty,) * 4)
            out.box.append(torch.zeros(0, 4))
            out.weight.append(torch.zeros(0))
            out.cls.append(empty)
    return out


def decode(outputs: list[torch.Tensor], config: AMCDConfig) -> torch.Tensor:
    """``(B, N, 5 + C)``: boxes (x1, y1, x2, y2 in input pixels), objectness and class
    probabilities, from the raw maps."""
    anchors = config.scaled_anchors()
    rows = []
    for s, o in enumerate(outputs):
        B, A, H, W, _ = o.shape
        gy, gx = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
        grid = torch.stack([gx, gy], -1).to(o.dtype)
        xy = (torch.sigmoid(o[..., :2]) + grid) * STRIDES[s]
        wh = torch.exp(o[..., 2:4].clamp(max=8.0)) * anchors[s].view(1, A, 1, 1, 2)
        boxes = torch.cat([xy - wh / 2, xy + wh / 2], -1)
        rows.append(torch.cat([boxes, torch.sigmoid(o[..., 4:])], -1).view(B, -1, o.shape[-1]))
    return torch.cat(rows, 1)


def amcd_loss(
    outputs: list[torch.Tensor],
    targets: list[torch.Tensor],
    config: AMCDConfig,
    loss_config: LossConfig = LossConfig(),
) -> tuple[torch.Tensor, dict[str, float]]:
    """Total loss and its parts (box, obj, cls) for logging."""
    lc = loss_config
    shapes = [(o.shape[2], o.shape[3]) for o in outputs]
    tg = assign(targets, config, shapes)
    B = outputs[0].shape[0]
    with torch.no_grad():
        decoded = decode([o.detach() for o in outputs], config)[..., :4]
    ignore = torch.zeros(decoded.shape[:2], dtype=torch.bool)
    for b, t in enumerate(targets):
        if len(t):
            ignore[b] = box_iou(decoded[b], t[:, 1:5]).amax(dim=1) > lc.ignore_iou
    box_loss = outputs[0].new_zeros(())
    cls_loss = outputs[0].new_zeros(())
    obj_loss = outputs[0].new_zeros(())
    offset = 0
    for s, o in enumerate(outputs):
        n = o.shape[1] * o.shape[2] * o.shape[3]
        obj_target = torch.zeros(o.shape[:4])
        mask = ~ignore[:, offset : offset + n].view(o.shape[:4])
        offset += n
        b, a, gy, gx = tg.index[s]
        if len(b):
            p = o[b, a, gy, gx]
            w = tg.weight[s]
            xy_err = (torch.sigmoid(p[:, :2]) - tg.box[s][:, :2]).pow(2).sum(-1)
            wh_err = (p[:, 2:4] - tg.box[s][:, 2:4]).pow(2).sum(-1)
            box_loss = box_loss + (w * (xy_err + wh_err)).sum()
            onehot = functional.one_hot(tg.cls[s], config.num_classes).to(p.dtype)
            cls_loss = cls_loss + focal_bce(p[:, 5:], onehot, lc.alpha, lc.gamma).sum()
            obj_target[b, a, gy, gx] = 1.0
            mask[b, a, gy, gx] = True
        obj = focal_bce(o[..., 4], obj_target, lc.alpha, lc.gamma)
        obj_loss = obj_loss + (obj * mask).sum()
    total = (lc.box_weight * box_loss + lc.obj_weight * obj_loss + lc.cls_weight * cls_loss) / B
    parts = {
        k: float(v.detach()) / B
        for k, v in (("box", box_loss), ("obj", obj_loss), ("cls", cls_loss))
    }
    return total, parts
