"""AMCD: the lightweight real-time corrosion detector (SPEC.md §5, thesis Ch. 4).

Backbone: one standard convolution and seven depthwise-separable convolutions (DSconv)
down to stride 32; the improved SPP (max-pools 3, 5, 7, stride 1, concatenated with their
input: feature maps, not vectors); four CBAM blocks (channel, then spatial attention);
three detection scales (strides 8, 16, 32) with three anchors each, in a YOLOv3-tiny-like
neck (upsample and concatenate). ``width`` multiplies every channel count.

Output per scale: ``(B, A, H, W, 5 + C)`` raw values (tx, ty, tw, th, objectness, classes).
"""

from dataclasses import dataclass, field

import torch
from torch import nn

DEFAULT_ANCHORS = (
    (14, 15), (18, 21), (31, 17),  # stride 8
    (25, 26), (20, 38), (36, 35),  # stride 16
    (30, 78), (63, 48), (93, 118),  # stride 32
)  # fmt: skip
STRIDES = (8, 16, 32)


@dataclass(frozen=True)
class AMCDConfig:
    num_classes: int
    width: float = 1.0
    input_size: int = 320
    anchors: tuple[tuple[float, float], ...] = DEFAULT_ANCHORS
    anchor_size: int = 320  # the input size the anchors are given for
    names: tuple[str, ...] = field(default=())
    # centre decoding, darknet's scale_x_y: x = (s·sigmoid(tx) − (s − 1)/2 + cell) · stride.
    # 1 is YOLOv3's (the offset stays inside its cell); 2 is YOLOv4/v5's, which lets the two
    # neighbouring cells nearest the centre predict a box too (multi-positive assignment)
    xy_scale: float = 1.0

    def scaled_anchors(self) -> torch.Tensor:
        """``(3, 3, 2)`` anchors in pixels of ``input_size``, per scale (stride 8, 16, 32)."""
        a = torch.tensor(self.anchors, dtype=torch.float32) * (self.input_size / self.anchor_size)
        return a.view(3, 3, 2)


def _ch(c: int, width: float) -> int:
    return max(8, int(round(c * width / 8)) * 8)


class ConvBN(nn.Sequential):
    """Conv → BatchNorm → LeakyReLU(0.1)."""

    def __init__(self, cin: int, cout: int, k: int = 3, s: int = 1, groups: int = 1) -> None:
        super().__init__(
            nn.Conv2d(cin, cout, k, s, k // 2, groups=groups, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(0.1, inplace=True),
        )


class DSConv(nn.Sequential):
    """Depthwise 3×3 (stride ``s``) then pointwise 1×1, each with BN and LeakyReLU."""

    def __init__(self, cin: int, cout: int, s: int = 1) -> None:
        super().__init__(ConvBN(cin, cin, 3, s, groups=cin), ConvBN(cin, cout, 1))


class ImprovedSPP(nn.Module):
    """Max-pools of kernel 3, 5, 7 (stride 1, same padding) concatenated with the input:
    ``(B, C, H, W) → (B, 4C, H, W)``."""

    def __init__(self, kernels: tuple[int, ...] = (3, 5, 7)) -> None:
        super().__init__()
        self.pools = nn.ModuleList(nn.MaxPool2d(k, 1, k // 2) for k in kernels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, *(p(x) for p in self.pools)], dim=1)


class CBAM(nn.Module):
    """Convolutional block attention: channel attention (shared MLP over average- and
    max-pooled descriptors), then spatial attention (7×7 conv over channel mean and max)."""

    def __init__(self, channels: int, reduction: int = 8, kernel: int = 7) -> None:
        super().__init__()
        hidden = max(channels // reduction, 4)
        self.mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, 1), nn.ReLU(inplace=True), nn.Conv2d(hidden, channels, 1)
        )
        self.spatial = nn.Conv2d(2, 1, kernel, padding=kernel // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        avg = torch.mean(x, dim=(2, 3), keepdim=True)
        mx = torch.amax(x, dim=(2, 3), keepdim=True)
        x = x * torch.sigmoid(self.mlp(avg) + self.mlp(mx))
        s = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.spatial(s))


class AMCD(nn.Module):
    def __init__(self, config: AMCDConfig) -> None:
        super().__init__()
        self.config = config
        w = config.width
        c16, c32, c64, c128, c256 = (_ch(c, w) for c in (16, 32, 64, 128, 256))
        self.stem = ConvBN(3, c16, 3, 2)  # the one standard convolution, stride 2
        self.ds1 = DSConv(c16, c32, 2)  # 4
        self.ds2 = DSConv(c32, c64, 2)  # 8  → P3
        self.ds3 = DSConv(c64, c128, 2)  # 16
        self.ds4 = DSConv(c128, c128, 1)  # 16 → P4
        self.ds5 = DSConv(c128, c256, 2)  # 32
        self.ds6 = DSConv(c256, c256, 1)  # 32
        self.spp = ImprovedSPP()
        self.ds7 = DSConv(4 * c256, c256, 1)  # 32 → P5 (after SPP)
        self.cbam5 = CBAM(c256)
        self.lat5 = ConvBN(c256, c128, 1)
        self.cbam4 = CBAM(c128 + c128)
        self.lat4 = ConvBN(c128 + c128, c64, 1)
        self.cbam3 = CBAM(c64 + c64)
        self.cbam_spp = CBAM(4 * c256)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        out = 3 * (5 + config.num_classes)
        self.head5 = nn.Sequential(DSConv(c256, c256), nn.Conv2d(c256, out, 1))
        self.head4 = nn.Sequential(DSConv(2 * c128, c128), nn.Conv2d(c128, out, 1))
        self.head3 = nn.Sequential(DSConv(2 * c64, c64), nn.Conv2d(c64, out, 1))
        self._init_bias()

    def _init_bias(self) -> None:
        """Objectness biased towards 'no object' (prior 0.01), as detectors usually start."""
        for head in (self.head3, self.head4, self.head5):
            conv = head[-1]
            b = conv.bias.detach().view(3, -1)
            b[:, 4] = -4.6
            conv.bias = nn.Parameter(b.view(-1))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """``(B, 3, S, S)`` in [0, 1] → three ``(B, 3, S/s, S/s, 5 + C)`` maps (s = 8, 16, 32)."""
        p3 = self.ds2(self.ds1(self.stem(x)))
        p4 = self.ds4(self.ds3(p3))
        p5 = self.ds7(self.cbam_spp(self.spp(self.ds6(self.ds5(p4)))))
        p5 = self.cbam5(p5)
        n4 = self.cbam4(torch.cat([self.up(self.lat5(p5)), p4], dim=1))
        n3 = self.cbam3(torch.cat([self.up(self.lat4(n4)), p3], dim=1))
        outs = [self.head3(n3), self.head4(n4), self.head5(p5)]
        return [
            o.view(o.shape[0], 3, -1, o.shape[2], o.shape[3]).permute(0, 1, 3, 4, 2).contiguous()
            for o in outs
        ]


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
