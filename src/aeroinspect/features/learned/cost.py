"""What a keypoint network costs: parameters and FLOPs, both counted by
``torch.utils.flop_counter`` for every network alike.

PyTorch's counter knows convolutions and matrix products but not bilinear sampling;
we add 7 FLOPs per sampled value (4 multiplies, 3 adds; the interpolation weights
themselves are not counted) for ``grid_sample`` — our deformable convolution is sampling
plus a matrix product — and for torchvision's ``deform_conv2d`` (its products counted
too), so that either implementation costs the same.
"""

import torch
from torch import nn


def _deform_conv2d_flops(input_shape, weight_shape, *_args, out_shape=None, **_kw) -> int:
    n, cin = input_shape[0], input_shape[1]
    cout, cin_g, kh, kw = weight_shape
    hout, wout = out_shape[2], out_shape[3]
    macs = n * cout * hout * wout * cin_g * kh * kw
    samples = n * cin * kh * kw * hout * wout
    return 2 * macs + 7 * samples


def _grid_sample_flops(input_shape, grid_shape, *_args, out_shape=None, **_kw) -> int:
    n, c = input_shape[0], input_shape[1]
    return 7 * n * c * grid_shape[1] * grid_shape[2]


def _custom() -> dict:
    import torchvision  # noqa: F401  (registers torch.ops.torchvision)

    return {
        torch.ops.torchvision.deform_conv2d: _deform_conv2d_flops,
        torch.ops.aten.grid_sampler_2d: _grid_sample_flops,
    }


def parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def flops(model: nn.Module, height: int = 240, width: int = 320) -> tuple[int, dict[str, int]]:
    """Total FLOPs of one forward pass on a ``(1, 1, height, width)`` image, and per op.

    The counter is imported here, not with the package: it pulls in Triton, whose import
    crashes a process that already holds MuJoCo's EGL context (the simulator)."""
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.zeros(1, 1, height, width)
    counter = FlopCounterMode(display=False, custom_mapping=_custom())
    with counter, torch.no_grad():
        model.eval()(x)
    per_op = {str(k): int(v) for k, v in counter.get_flop_counts()["Global"].items()}
    return int(counter.get_total_flops()), per_op
