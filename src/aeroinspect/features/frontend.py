"""Front ends: an enhancer and a keypoint detector, selected by name (SPEC §3). The ORB
front ends differ in their threshold policy: ``th`` and ``afe`` take λ from the raw frame
(the enhancement step computes it anyway; §5.3.2), the others use ORB-SLAM3's fixed
thresholds. ``learned`` runs the lightweight keypoint network of SPEC §4.
"""

from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.enhance import contrast, enhance, histogram, to_grey
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.features.orb import Features, ORBConfig, ORBExtractor

DEFAULT_KEYPOINT_MODEL = Path(__file__).parent / "learned" / "weights" / "vessel.onnx"
# the same network with ReLU, distilled from it: faster, not yet the default (README)
RELU_KEYPOINT_MODEL = DEFAULT_KEYPOINT_MODEL.with_name("vessel-relu.onnx")


@dataclass(frozen=True)
class FrontEnd:
    """``enhancer``: an enhancement method name (``identity`` for none); ``detector``:
    ``orb`` or ``learned``; ``threshold``: the ORB policy, ``fixed`` or ``adaptive``
    (unused by ``learned``)."""

    name: str
    enhancer: str
    threshold: str
    detector: str = "orb"


FRONTENDS: dict[str, FrontEnd] = {
    f.name: f
    for f in (
        FrontEnd("orb", "identity", "fixed"),
        FrontEnd("he", "he", "fixed"),
        FrontEnd("clahe", "clahe", "fixed"),
        FrontEnd("agcwd", "agcwd", "fixed"),
        FrontEnd("iagc", "iagcwd", "fixed"),
        FrontEnd("ie", "afe", "fixed"),
        FrontEnd("th", "identity", "adaptive"),
        FrontEnd("afe", "afe", "adaptive"),
        FrontEnd("learned", "identity", "fixed", "learned"),
    )
}


def get_frontend(name: str) -> FrontEnd:
    try:
        return FRONTENDS[name]
    except KeyError:
        raise ConfigError(
            f"unknown front end {name!r}; choose one of: {', '.join(FRONTENDS)}"
        ) from None


class FrontEndRunner:
    """Enhance a frame and extract ORB features from it, as one named front end does."""

    descriptor = (32, np.uint8)  # width and type of a descriptor

    def __init__(self, frontend: FrontEnd, config: ORBConfig = ORBConfig()) -> None:
        if frontend.detector != "orb":
            raise ConfigError(f"{frontend.name} is not an ORB front end; use make_runner")
        self.frontend = frontend
        self.extractor = ORBExtractor(replace(config, threshold=frontend.threshold))

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, Features]:
        """The enhanced grey frame and its features."""
        enhanced, features, _ = self.with_levels(image)
        return enhanced, features

    def with_levels(self, image: np.ndarray) -> tuple[np.ndarray, Features, list[np.ndarray]]:
        """The enhanced grey frame, its features and the pyramid they came from."""
        grey = to_grey(image)
        lam = contrast(histogram(grey))
        enhanced = enhance(grey, self.frontend.enhancer)
        levels = self.extractor.pyramid(enhanced)
        return enhanced, self.extractor.extract(enhanced, lam, levels), levels


class LearnedFrontEndRunner:
    """Enhance a frame and run the keypoint network on it in ONNX Runtime: up to ``top_k``
    keypoints at one scale (octave 0, angle 0) with 256-d unit descriptors, which
    the matchers compare by angle on the Hamming scale. A keypoint's ``scale`` is the size
    of the network's pixel in the frame (1 / ``scale``: 2 px at 0.5), as an ORB
    keypoint's is its octave's scale factor: it is located to about that, and stereo
    matching's row band (2 × scale rows), tracking's search radius and the reprojection
    errors' σ follow it. (Until session 30 it was 1: on a dark low-texture glide 2/3 of
    the left keypoints found no right one within ±2 rows — 92 stereo points on frame 0,
    134 with the band the network's pixel asks — and the ELU network's ATE was 47.0 mm on
    the dark rendered room, 17.0 on the room and 134 on KITTI: 23.3, 12.9 and 66 since.)
    ``model``: an exported ``.onnx`` or a ``keypoints train`` checkpoint (exported on the
    way in); None: the shipped network.
    ``extractor`` is a one-level ORB extractor whose pyramid (the image itself) the stereo
    matcher refines on.

    ``scale``: the network sees the frame resized by this factor (area averaging; sides
    rounded down to multiples of 8), and the keypoints, refined to sub-pixel on its
    heatmap, are mapped back to the frame. The shipped network learned on 320×240
    images, so 0.5 puts a 752×480 frame near the pixel scale it was trained at; the
    averaging also halves the sensor noise the detector sees. ``threads``: ONNX Runtime's
    threads per image (1 where the two images of a stereo pair run at once: on 2 cores
    two runs of 2 threads each took 94–99 ms of features a EuRoC frame, of 1 each 79;
    with the Elu rewritten (:func:`~aeroinspect.features.learned.deploy.vectorised_elu`)
    43 ms, while one run of 2 threads on the left image, the right image matched by
    optical flow, took 62). ``vessel-relu.onnx``, shipped beside the default, is the same
    network with ReLU in place of ELU, which ONNX Runtime fuses into the convolutions
    (see :class:`~aeroinspect.features.learned.model.LightConfig`): a third faster, but
    not yet the default: since the keypoints' scale it initialises on the darkest
    low-texture glide and tracks the baseline's sequences as well (14.2 mm on the room,
    22.1 on the dark one), but drifts 2.05 cm off the wall test's slide (under 2 asked)."""

    def __init__(
        self,
        frontend: FrontEnd,
        model: Path | None = None,
        top_k: int = 1000,
        threshold: float = 0.005,
        scale: float = 0.5,
        threads: int = 2,
    ) -> None:
        from aeroinspect.features.learned import ExtractConfig, KeypointExtractor
        from aeroinspect.features.learned.deploy import open_network

        if not 0 < scale <= 1:
            raise ConfigError(f"learned front end scale {scale}: expected 0 < scale ≤ 1")
        path = DEFAULT_KEYPOINT_MODEL if model is None else model
        if not path.is_file():
            raise InputError(
                f"{path}: no trained keypoint network; train one with `aeroinspect keypoints"
                " train` and give it with --keypoint-model"
            )
        self.frontend, self.scale = frontend, scale
        self.extractor = ORBExtractor(ORBConfig(n_levels=1))
        config = ExtractConfig(threshold, nms_radius=4, border=8, top_k=top_k, subpixel=True)
        network = open_network(path, threads)
        if "desc" not in network.outputs:
            raise InputError(f"{path}: a detector without descriptors cannot track")
        self.network = KeypointExtractor(network, config)

    @cached_property
    def descriptor(self) -> tuple[int, type]:
        """Width and type of a descriptor: the network's, from a run on a small image."""
        import torch

        model = self.network.model
        probe = dict(zip(model.outputs, model(torch.zeros((1, 1, 64, 64))), strict=True))
        return int(probe["desc"].shape[1]), np.float32

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, Features]:
        """The enhanced grey frame and its learned features."""
        enhanced = enhance(to_grey(image), self.frontend.enhancer)
        h, w = enhanced.shape
        small = enhanced
        if self.scale != 1:
            size = (int(w * self.scale) // 8 * 8, int(h * self.scale) // 8 * 8)
            if min(size) < 16:
                raise InputError(f"a {w}x{h} frame is too small for the network at {self.scale}")
            small = cv2.resize(enhanced, size, interpolation=cv2.INTER_AREA)
        kp = self.network(small)
        n = len(kp)
        # pixel centres: x_frame + 0.5 = (x_small + 0.5) · w / w_small
        sx, sy = w / small.shape[1], h / small.shape[0]
        xy = (kp.xy + 0.5) * np.array([sx, sy], np.float32) - 0.5
        features = Features(
            xy=xy.astype(np.float32),
            octave=np.zeros(n, np.int32),
            scale=np.full(n, 0.5 * (sx + sy), np.float32),
            angle=np.zeros(n, np.float32),
            response=kp.scores.astype(np.float32),
            descriptors=kp.descriptors,
            second_pass=np.zeros(n, bool),
            thresholds=(0, 0),
            second_pass_cells=0,
        )
        return enhanced, features

    def with_levels(self, image: np.ndarray) -> tuple[np.ndarray, Features, list[np.ndarray]]:
        """The enhanced grey frame, its features and the one-level pyramid stereo matching
        refines on."""
        enhanced, features = self(image)
        return enhanced, features, [enhanced]


def make_runner(
    frontend: FrontEnd,
    config: ORBConfig = ORBConfig(),
    keypoint_model: Path | None = None,
    threads: int = 2,
) -> "Runner":
    """The runner of a front end: ORB with its settings, or the keypoint network
    (``keypoint_model``: a ``keypoints train`` checkpoint; None: the shipped one; run on
    ``threads`` ONNX Runtime threads)."""
    if frontend.detector == "learned":
        return LearnedFrontEndRunner(
            frontend, keypoint_model, top_k=config.n_features, threads=threads
        )
    return FrontEndRunner(frontend, config)


Runner = FrontEndRunner | LearnedFrontEndRunner
