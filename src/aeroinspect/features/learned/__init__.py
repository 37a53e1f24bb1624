"""Learned keypoints (SPEC §4): the lightweight network, SuperPoint's architecture, the
MagicPoint teacher, their cost, and keypoint extraction."""

from aeroinspect.features.learned.cost import flops, parameters
from aeroinspect.features.learned.extract import (
    ExtractConfig,
    KeypointExtractor,
    Keypoints,
    nms,
    sample_descriptors,
    select,
)
from aeroinspect.features.learned.model import (
    DeformBlock,
    DSConv,
    LightConfig,
    LightKeypointNet,
    MagicPoint,
    SuperPointNet,
    deform_conv3x3,
    heatmap,
    load_magicpoint,
)

__all__ = [
    "DSConv",
    "DeformBlock",
    "ExtractConfig",
    "KeypointExtractor",
    "Keypoints",
    "LightConfig",
    "LightKeypointNet",
    "MagicPoint",
    "SuperPointNet",
    "deform_conv3x3",
    "flops",
    "heatmap",
    "load_magicpoint",
    "nms",
    "parameters",
    "sample_descriptors",
    "select",
]
