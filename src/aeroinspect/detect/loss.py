"""The AMCD loss (thesis Eq. 4.2 with the focal modulation of Eq. 4.1, or the modern recipe's
CIoU box term), target assignment and decoding.

Targets, by the model's ``xy_scale`` (``AMCDConfig``):

- ``xy_scale == 1`` (YOLOv3's, the thesis'): each ground-truth box goes to the one anchor (of
  all nine) whose shape overlaps it most (IoU of widths and heights), at that anchor's scale,
  in the cell holding its centre.
- ``xy_scale > 1`` (YOLOv5's multi-positive assignment): to every anchor whose width and
  height ratios to the box are all within ``anchor_t`` (and always to the best one), at each
  scale, in the centre's cell and in the two neighbouring cells nearest the centre. Each
  positive of a box weighs 1 / (its box's positives), so a box counts once in total.

Loss, summed over the batch and divided by the batch size:

- box, ``box="mse"`` (Eq. 4.2): squared error of the decoded centre offset against the offset
  in the cell, and of (tw, th) against log(w / anchor_w, h / anchor_h); ``box="ciou"``:
  1 − CIoU of the decoded box with the ground truth (Zheng et al. 2020, as YOLOv4–v8 train).
  Both weighted by (2 − w·h), w and h normalised to the image (small boxes count more);
- objectness and classes: binary cross-entropy with the focal modulation
  −α_t |t − p|^γ log p_t (α = 0.5, γ = 2): for 0/1 targets exactly the standard focal form
  FL = −α_t (1 − p_t)^γ log p_t (SPEC.md §5), and for a soft target t the quality focal loss
  (Li et al. 2020). With ``iou_objectness`` a positive's objectness target is the IoU of its
  decoded box with its ground truth (YOLOv5's ``gr = 1``), so that the score ranks boxes by
  how well they fit. Negatives whose decoded box already overlaps a ground truth by more than
  ``ignore_iou`` are left out of the objectness term (YOLOv3's rule).
"""

import math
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
    box: str = "mse"  # "mse" (thesis Eq. 4.2) or "ciou"
    iou_objectness: bool = False  # a positive's objectness target: its IoU (else 1)
    anchor_t: float = 4.0  # multi-positive: the widest width or height ratio to an anchor


RECIPE = LossConfig(box="ciou", iou_objectness=True)  # what `detect train` uses by default


def focal_bce(
    logits: torch.Tensor, target: torch.Tensor, alpha: float, gamma: float
) -> torch.Tensor:
    """Element-wise focal binary cross-entropy: the standard form for 0/1 targets, the
    quality focal loss (|t − p|^γ modulation) for soft ones."""
    p = torch.sigmoid(logits)
    ce = functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    alpha_t = alpha * target + (1 - alpha) * (1 - target)
    return alpha_t * (target - p).abs() ** gamma * ce


def ciou(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of paired boxes given as (cx, cy, w, h): IoU − ρ²/c² − α·v, with ρ the
    centre distance, c the enclosing box's diagonal and v the aspect-ratio consistency."""
    a1, a2 = a[:, :2] - a[:, 2:] / 2, a[:, :2] + a[:, 2:] / 2
    b1, b2 = b[:, :2] - b[:, 2:] / 2, b[:, :2] + b[:, 2:] / 2
    inter = (torch.min(a2, b2) - torch.max(a1, b1)).clamp(min=0).prod(-1)
    union = a[:, 2:].prod(-1) + b[:, 2:].prod(-1) - inter + eps
    iou = inter / union
    c2 = (torch.max(a2, b2) - torch.min(a1, b1)).pow(2).sum(-1) + eps
    rho2 = (a[:, :2] - b[:, :2]).pow(2).sum(-1)
    v = (4 / math.pi**2) * (
        torch.atan(b[:, 2] / (b[:, 3] + eps)) - torch.atan(a[:, 2] / (a[:, 3] + eps))
    ).pow(2)
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - rho2 / c2 - alpha * v


@dataclass
class Targets:
    """Per scale: indices (image, anchor, gy, gx) of the positives, their box targets
    (tx, ty in cells from the cell's corner; log w, h ratios), box weights, class indices
    and shares (1 / the positives of their box)."""

    index: list[tuple[torch.Tensor, ...]]
    box: list[torch.Tensor]
    weight: list[torch.Tensor]
    cls: list[torch.Tensor]
    share: list[torch.Tensor]


def assign(
    targets: list[torch.Tensor],
    config: AMCDConfig,
    shapes: list[tuple[int, int]],
    anchor_t: float = 4.0,
) -> Targets:
    """``targets``: per image ``(n, 5)`` rows (class, x1, y1, x2, y2) in input pixels;
    ``shapes``: (H, W) of each output grid. The box targets are (tx, ty) the centre's offset
    from the cell's corner in cells and (tw, th) the log size ratios to the anchor; the weight
    (2 − w·h) is divided by the number of positives the box got."""
    anchors = config.scaled_anchors().view(9, 2)
    size = float(config.input_size)
    rows = [torch.cat([torch.full((len(t), 1), float(b)), t[:, :5].float()], 1)
            for b, t in enumerate(targets) if len(t)]  # fmt: skip
    out = Targets([], [], [], [], [])
    if not rows:
        for _ in STRIDES:
            empty = torch.zeros(0, dtype=torch.long)
            out.index.append((empty,) * 4)
            out.box.append(torch.zeros(0, 4))
            out.weight.append(torch.zeros(0))
            out.cls.append(empty)
            out.share.append(torch.zeros(0))
        return out
    t = torch.cat(rows)  # (n, 6): image, class, x1, y1, x2, y2
    wh = (t[:, 4:6] - t[:, 2:4]).clamp(min=1e-3)
    centre = (t[:, 2:4] + t[:, 4:6]) / 2
    inter = torch.min(wh[:, None], anchors[None]).prod(-1)
    best = (inter / (wh.prod(-1)[:, None] + anchors.prod(-1)[None] - inter)).argmax(dim=1)
    multi = config.xy_scale > 1.0
    if multi:
        ratio = wh[:, None] / anchors[None]
        match = torch.max(ratio, 1 / ratio).amax(-1) < anchor_t  # (n, 9)
        match[torch.arange(len(t)), best] = True
    else:
        match = functional.one_hot(best, 9).bool()
    picks = []  # per scale: (target index, anchor in scale, gx, gy, tx, ty)
    for s, stride in enumerate(STRIDES):
        h, w = shapes[s]
        g = centre / stride
        ti, a = match[:, 3 * s : 3 * s + 3].nonzero(as_tuple=True)
        gs = g[ti]
        cells = [gs.floor()]
        if multi:  # the neighbours on the centre's side, where they exist
            frac = gs - gs.floor()
            inv = torch.tensor([w, h], dtype=gs.dtype) - gs
            ifrac = inv - inv.floor()
            for axis, step in ((0, (-1, 0)), (1, (0, -1))):
                near = (frac[:, axis] < 0.5) & (gs[:, axis] > 1)
                cells.append(torch.where(near[:, None], gs.floor() + torch.tensor(step), -1))
            for axis, step in ((0, (1, 0)), (1, (0, 1))):
                near = (ifrac[:, axis] < 0.5) & (inv[:, axis] > 1)
                cells.append(torch.where(near[:, None], gs.floor() + torch.tensor(step), -1))
        rows_s = []
        for c in cells:
            ok = c[:, 0] >= 0
            cx = c[ok, 0].clamp(0, w - 1)
            cy = c[ok, 1].clamp(0, h - 1)
            rows_s.append((ti[ok], a[ok], cx, cy, gs[ok] - torch.stack([cx, cy], 1)))
        picks.append(rows_s)
    counts = torch.zeros(len(t))
    for rows_s in picks:
        for ti, *_ in rows_s:
            counts += torch.bincount(ti, minlength=len(t)).float()
    for s, rows_s in enumerate(picks):
        ti = torch.cat([r[0] for r in rows_s])
        a = torch.cat([r[1] for r in rows_s])
        gx = torch.cat([r[2] for r in rows_s]).long()
        gy = torch.cat([r[3] for r in rows_s]).long()
        off = torch.cat([r[4] for r in rows_s])
        k = 3 * s + a
        box = torch.cat([off, torch.log(wh[ti] / anchors[k])], 1)
        weight = (2.0 - wh[ti].prod(-1) / (size * size)) / counts[ti]
        out.index.append((t[ti, 0].long(), a, gy, gx))
        out.box.append(box)
        out.weight.append(weight)
        out.cls.append(t[ti, 1].long())
        out.share.append(1.0 / counts[ti])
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
        k = config.xy_scale
        xy = (torch.sigmoid(o[..., :2]) * k - (k - 1) / 2 + grid) * STRIDES[s]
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
    tg = assign(targets, config, shapes, lc.anchor_t)
    B = outputs[0].shape[0]
    anchors = config.scaled_anchors()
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
            k = config.xy_scale
            pxy = torch.sigmoid(p[:, :2]) * k - (k - 1) / 2
            tbox = tg.box[s]
            if lc.box == "ciou" or lc.iou_objectness:
                anchor = anchors[s][a] / STRIDES[s]  # in cells
                fit = ciou(
                    torch.cat([pxy, torch.exp(p[:, 2:4].clamp(max=8.0)) * anchor], 1),
                    torch.cat([tbox[:, :2], torch.exp(tbox[:, 2:4]) * anchor], 1),
                )
            if lc.box == "ciou":
                box_loss = box_loss + (w * (1.0 - fit)).sum()
            else:
                xy_err = (pxy - tbox[:, :2]).pow(2).sum(-1)
                wh_err = (p[:, 2:4] - tbox[:, 2:4]).pow(2).sum(-1)
                box_loss = box_loss + (w * (xy_err + wh_err)).sum()
            onehot = functional.one_hot(tg.cls[s], config.num_classes).to(p.dtype)
            focal = focal_bce(p[:, 5:], onehot, lc.alpha, lc.gamma)
            cls_loss = cls_loss + (tg.share[s][:, None] * focal).sum()
            obj_target[b, a, gy, gx] = fit.detach().clamp(0, 1) if lc.iou_objectness else 1.0
            mask[b, a, gy, gx] = True
        obj = focal_bce(o[..., 4], obj_target, lc.alpha, lc.gamma)
        obj_loss = obj_loss + (obj * mask).sum()
    total = (lc.box_weight * box_loss + lc.obj_weight * obj_loss + lc.cls_weight * cls_loss) / B
    parts = {
        k: float(v.detach()) / B
        for k, v in (("box", box_loss), ("obj", obj_loss), ("cls", cls_loss))
    }
    return total, parts
