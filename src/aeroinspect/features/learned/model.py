"""Keypoint networks of SPEC §4: our lightweight detector-descriptor, SuperPoint's
architecture (for the comparison of size and speed) and the MagicPoint teacher.

Every network maps a grey ``(B, 1, H, W)`` float image in [0, 1] (H, W multiples of 8) to
``semi (B, 65, H/8, W/8)`` — cell-wise logits over the 64 pixels of each 8×8 cell and a
"no keypoint" bin — and, except MagicPoint, ``desc (B, D, H/8, W/8)`` coarse descriptors.
"""

import pickle
import struct
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional

from aeroinspect.errors import InputError

ACTIVATIONS = ("elu", "relu")


def activation(name: str) -> nn.Module:
    """The activation module of a :class:`LightConfig` name: ``elu`` (SPEC §4) or ``relu``
    (the faster form: ONNX Runtime fuses it into the convolution before it, where each
    ELU is an extra pass over the tensor; see :class:`LightConfig`)."""
    if name == "elu":
        return nn.ELU(inplace=True)
    if name == "relu":
        return nn.ReLU(inplace=True)
    raise InputError(f"activation {name!r}: expected one of {', '.join(ACTIVATIONS)}")


class DSConv(nn.Sequential):
    """Depthwise 3×3 (stride ``stride``) → BN → act → pointwise 1×1 → BN → act (ELU unless
    ``act_name`` says otherwise; ``act`` False: no activation at the end)."""

    def __init__(
        self, cin: int, cout: int, stride: int = 1, act: bool = True, act_name: str = "elu"
    ) -> None:
        super().__init__(
            nn.Conv2d(cin, cin, 3, stride, 1, groups=cin, bias=False),
            nn.BatchNorm2d(cin),
            activation(act_name),
            nn.Conv2d(cin, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
            activation(act_name) if act else nn.Identity(),
        )


def deform_conv3x3(x: torch.Tensor, offset: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """A 3×3 deformable convolution (stride 1, padding 1), the same operation as
    ``torchvision.ops.deform_conv2d`` (offsets ``(B, 18, H, W)`` as (dy, dx) per tap in
    row-major kernel order; zero outside the image), written as bilinear sampling
    (``grid_sample``) and a contraction: on the CPU its backward pass is about 10× faster
    than torchvision's, and it exports to ONNX's GridSample."""
    b, c, h, w = x.shape
    ys, xs = torch.meshgrid(
        torch.arange(h, dtype=x.dtype), torch.arange(w, dtype=x.dtype), indexing="ij"
    )
    ky, kx = torch.meshgrid(torch.arange(-1.0, 2.0), torch.arange(-1.0, 2.0), indexing="ij")
    off = offset.view(b, 9, 2, h, w)
    py = ys + ky.reshape(1, 9, 1, 1).to(x.dtype) + off[:, :, 0]
    px = xs + kx.reshape(1, 9, 1, 1).to(x.dtype) + off[:, :, 1]
    grid = torch.stack([2 * px / max(w - 1, 1) - 1, 2 * py / max(h - 1, 1) - 1], -1)
    sampled = functional.grid_sample(
        x, grid.view(b, 9 * h, w, 2), mode="bilinear", padding_mode="zeros", align_corners=True
    ).view(b, c * 9, h * w)
    return (weight.reshape(weight.shape[0], c * 9) @ sampled).view(b, -1, h, w)


class DeformBlock(nn.Module):
    """A 3×3 deformable convolution whose 18 offset channels (a 2-D shift per kernel tap)
    are predicted by a DSconv, then BN and the activation (ELU unless ``act_name`` says
    otherwise). The offsets start at zero (a plain conv).

    Training uses :func:`deform_conv3x3` (a backward pass ~4× faster on the CPU); eval
    mode uses torchvision's ``deform_conv2d``, the same operation, which exports to ONNX's
    DeformConv (~3× faster in ONNX Runtime than the GridSample form)."""

    def __init__(self, cin: int, cout: int, act_name: str = "elu") -> None:
        super().__init__()
        self.offset = DSConv(cin, 18, act=False, act_name=act_name)
        last = self.offset[3]
        nn.init.zeros_(last.weight)
        nn.init.zeros_(self.offset[4].weight)  # BN gamma 0: exactly zero offsets at first
        self.weight = nn.Parameter(torch.empty(cout, cin, 3, 3))
        nn.init.kaiming_uniform_(self.weight, a=1.0)
        self.bn = nn.BatchNorm2d(cout)
        self.act = activation(act_name)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        offset = self.offset(x)
        if self.training:
            out = deform_conv3x3(x, offset, self.weight)
        else:
            # imported here: torchvision pulls in Triton, which crashes a process that
            # already holds MuJoCo's EGL context, and ONNX inference never needs it
            from torchvision.ops import deform_conv2d

            out = deform_conv2d(x, offset, self.weight, padding=1)
        return self.act(self.bn(out))


@dataclass(frozen=True)
class LightConfig:
    """Widths of the four resolution stages (full, 1/2, 1/4, 1/8), the number of
    deformable blocks at 1/8, the descriptor size and the activation.

    ``activation``: ``elu`` is SPEC §4's. ``relu`` is a faster form, an option offered
    for speed: ONNX Runtime's CPU convolutions apply a ReLU in their own output loop, but
    run an ELU as separate passes over the tensor (four, vectorised, see
    :mod:`~aeroinspect.features.learned.deploy`), which were a third of the network's time
    at 376×240 (29.9 ms an image on one core with ELU, 20.6 with ReLU, same weights). The
    ReLU network is distilled from the ELU one (:mod:`~aeroinspect.features.learned.distill`)."""

    widths: tuple[int, int, int, int] = (16, 32, 64, 128)
    deformable: int = 2
    head: int = 128
    descriptor: int = 256
    activation: str = "elu"


class LightKeypointNet(nn.Module):
    """Ours: one standard 3×3 convolution at the input (and one at 1/2), depthwise-separable
    convolutions elsewhere, deformable convolutions with DSconv-predicted offsets at 1/8,
    one activation throughout (ELU, or ReLU for deployment); SuperPoint's two heads on
    DSconvs."""

    def __init__(self, config: LightConfig = LightConfig()) -> None:
        super().__init__()
        w1, w2, w3, w4 = config.widths
        self.config = config
        a = config.activation
        self.encoder = nn.Sequential(
            nn.Conv2d(1, w1, 3, 1, 1, bias=False), nn.BatchNorm2d(w1), activation(a),
            nn.Conv2d(w1, w2, 3, 2, 1, bias=False), nn.BatchNorm2d(w2), activation(a),
            DSConv(w2, w2, act_name=a), DSConv(w2, w3, 2, act_name=a),
            DSConv(w3, w3, act_name=a), DSConv(w3, w4, 2, act_name=a),
            DSConv(w4, w4, act_name=a),
            *[DeformBlock(w4, w4, a) for _ in range(config.deformable)],
        )  # fmt: skip
        self.detector = nn.Sequential(
            DSConv(w4, config.head, act_name=a), nn.Conv2d(config.head, 65, 1)
        )
        self.descriptor = nn.Sequential(
            DSConv(w4, config.head, act_name=a), nn.Conv2d(config.head, config.descriptor, 1)
        )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.encoder(x)
        return self.detector(f), self.descriptor(f)


def _vgg(channels: tuple[int, ...], bn: bool) -> nn.Sequential:
    """SuperPoint's VGG encoder: pairs of 3×3 convolutions, a 2×2 max-pool after the first
    three pairs."""
    layers: list[nn.Module] = []
    cin = 1
    for i, c in enumerate(channels):
        block = [nn.Conv2d(cin, c, 3, 1, 1), nn.ReLU(inplace=True)]
        if bn:
            block.append(nn.BatchNorm2d(c))
        layers.append(nn.Sequential(*block))
        if i % 2 == 1 and i < len(channels) - 1:
            layers.append(nn.MaxPool2d(2))
        cin = c
    return nn.Sequential(*layers)


class SuperPointNet(nn.Module):
    """SuperPoint's architecture (DeTone et al. 2018), untrained: for size and speed."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = _vgg((64, 64, 64, 64, 128, 128, 128, 128), bn=False)
        self.detector = nn.Sequential(
            nn.Conv2d(128, 256, 3, 1, 1), nn.ReLU(inplace=True), nn.Conv2d(256, 65, 1)
        )
        self.descriptor = nn.Sequential(
            nn.Conv2d(128, 256, 3, 1, 1), nn.ReLU(inplace=True), nn.Conv2d(256, 256, 1)
        )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.encoder(x)
        return self.detector(f), self.descriptor(f)


class MagicPoint(nn.Module):
    """SuperPoint's detector alone with batch norm after each ReLU, in the layout of the
    MIT-licensed ``mg_coco_s2.pth`` (shaofengzeng/SuperPoint-Pytorch): the teacher."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = _vgg((64, 64, 64, 64, 128, 128, 128, 128), bn=True)
        self.convPa = nn.Conv2d(128, 256, 3, 1, 1)
        self.bnPa = nn.BatchNorm2d(256)
        self.convPb = nn.Conv2d(256, 65, 1)
        self.bnPb = nn.BatchNorm2d(65)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.backbone(x)
        return self.bnPb(self.convPb(self.bnPa(functional.relu(self.convPa(f)))))


def _magicpoint_keys() -> dict[str, str]:
    """Our parameter names → the checkpoint's."""
    names = ["block1_1", "block1_2", "block2_1", "block2_2",
             "block3_1", "block3_2", "block4_1", "block4_2"]  # fmt: skip
    layer_of = [0, 1, 3, 4, 6, 7, 9, 10]  # index in our Sequential (pools between pairs)
    out = {}
    for name, i in zip(names, layer_of, strict=True):
        for j in (0, 2):
            for p in ("weight", "bias", "running_mean", "running_var", "num_batches_tracked"):
                if j == 0 and p not in ("weight", "bias"):
                    continue
                out[f"backbone.{i}.{j}.{p}"] = f"backbone.{name}.{j}.{p}"
    for conv in ("convPa", "convPb", "bnPa", "bnPb"):
        for p in ("weight", "bias", "running_mean", "running_var", "num_batches_tracked"):
            if conv.startswith("conv") and p not in ("weight", "bias"):
                continue
            out[f"{conv}.{p}"] = f"detector_head.{conv}.{p}"
    return out


def read_checkpoint(path: Path, what: str) -> object:
    """``torch.load`` of a weights-only file; a missing, truncated or foreign file is an
    :class:`InputError` naming ``what`` was expected."""
    if not path.is_file():
        raise InputError(f"{path}: no such {what}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, OSError, ValueError, EOFError, struct.error,
            pickle.UnpicklingError) as exc:  # fmt: skip
        raise InputError(f"{path}: not a {what} ({exc})") from None


def load_magicpoint(path: Path, state: object = None) -> MagicPoint:
    """The teacher from ``mg_coco_s2.pth`` (weights only); ``state``: the file's contents
    when the caller has read it already."""
    if state is None:
        state = read_checkpoint(path, "MagicPoint checkpoint")
    try:
        model = MagicPoint()
        model.load_state_dict({ours: state[theirs] for ours, theirs in _magicpoint_keys().items()})
    except (KeyError, RuntimeError, TypeError) as exc:
        raise InputError(f"{path}: not a MagicPoint checkpoint ({exc})") from None
    return model.eval()


def heatmap(semi: torch.Tensor) -> torch.Tensor:
    """``(B, 65, Hc, Wc)`` logits → ``(B, H, W)`` keypoint probabilities (softmax over the
    65 bins, the "no keypoint" bin dropped, cells unfolded to pixels)."""
    prob = functional.softmax(semi, dim=1)[:, :-1]
    return functional.pixel_shuffle(prob, 8)[:, 0]
