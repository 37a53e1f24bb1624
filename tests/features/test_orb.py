"""The ORB extractor: budgets, the two passes, coverage, rotation awareness, determinism."""

import itertools

import cv2
import numpy as np
import pytest

from aeroinspect.cli.features import coverage
from aeroinspect.errors import ConfigError, InvalidImageError
from aeroinspect.features import (
    ORBConfig,
    ORBExtractor,
    descriptor_matches,
    rotation_consistent,
)
from aeroinspect.features.orb import two_pass_corners


def test_level_budgets_are_geometric_and_sum_to_n() -> None:
    budgets = ORBConfig().level_budgets()
    assert sum(budgets) == 1000 and len(budgets) == 8
    assert budgets[:3] == [217, 181, 151]  # 1000·(1 − 1/1.2)/(1 − 1.2^−8) = 217.0
    assert all(a > b for a, b in itertools.pairwise(budgets))


@pytest.mark.parametrize("n", [50, 500, 1000, 2000])
def test_never_more_keypoints_than_the_budget(real_frames, n: int) -> None:
    config = ORBConfig(n_features=n)
    feats = ORBExtractor(config).extract(real_frames["tum"])
    assert len(feats) <= n
    assert np.all(np.bincount(feats.octave, minlength=8) <= config.level_budgets())
    assert feats.descriptors.shape == (len(feats), 32) and feats.descriptors.dtype == np.uint8


def test_second_pass_only_in_cells_the_first_left_empty(real_frames) -> None:
    extractor = ORBExtractor()
    image = (real_frames["euroc"] * 0.3).astype(np.uint8)  # dim: many empty cells
    feats = extractor.extract(image)
    assert feats.second_pass.any() and (~feats.second_pass).any()
    for octave, level in enumerate(extractor.pyramid(image)):
        inset = ORBConfig().edge_threshold - 3  # FAST reads 3 px around its pixel
        region = level[inset:-inset, inset:-inset]
        h, w = region.shape
        nx, ny = round(w / 30), round(h / 30)
        first = cv2.KeyPoint_convert(cv2.FastFeatureDetector_create(20, True).detect(region))
        occupied = {(int(y) * ny // h, int(x) * nx // w) for x, y in first}
        sel = (feats.octave == octave) & feats.second_pass
        for x, y in feats.xy[sel] / extractor.scales[octave] - inset:
            assert (round(y) * ny // h, round(x) * nx // w) not in occupied


@pytest.mark.parametrize("edge", [16, 19, 31])
def test_keypoints_keep_the_edge_threshold_from_every_level_border(real_frames, edge) -> None:
    extractor = ORBExtractor(ORBConfig(edge_threshold=edge))
    image = real_frames["euroc"]
    feats = extractor.extract(image)
    shapes = [level.shape for level in extractor.pyramid(image)]
    level_xy = np.rint(feats.xy / feats.scale[:, None])
    h, w = np.array(shapes)[feats.octave].T
    assert len(feats) > 500
    assert level_xy.min() >= edge
    assert np.all(level_xy[:, 0] < w - edge) and np.all(level_xy[:, 1] < h - edge)
    assert level_xy.min() <= edge + 2  # and comes close to it


def positions(kps) -> np.ndarray:
    return np.asarray(cv2.KeyPoint_convert(kps) if kps else np.zeros((0, 2))).astype(int)


@pytest.mark.parametrize("gain", [1.0, 0.3, 0.05])
def test_the_blanked_second_pass_equals_a_masked_whole_level_run(real_frames, gain: float) -> None:
    """The second pass on the blanked level gives exactly ORB-SLAM's two passes: FAST at
    θ_ini, then FAST at θ_min masked to the cells the first left empty (both with
    suppression), on bright, dim and dark noisy frames."""
    rng = np.random.default_rng(0)
    for image in real_frames.values():
        noisy = image * gain + rng.normal(0, 2.0 if gain < 1 else 0.0, image.shape)
        level = np.clip(noisy, 0, 255).astype(np.uint8)
        h, w = level.shape
        nx, ny = round(w / 30), round(h / 30)
        fast = cv2.FastFeatureDetector_create
        first = positions(fast(20, True).detect(level))
        occupied = np.zeros((ny, nx), bool)
        occupied[first[:, 1] * ny // h, first[:, 0] * nx // w] = True
        rows = (np.arange(h) * ny // h)[:, None]
        cols = (np.arange(w) * nx // w)[None, :]
        mask = np.where(occupied[rows, cols], 0, 255).astype(np.uint8)
        second = positions(fast(7, True).detect(level, mask))
        xs, ys, _, is_second, empty = two_pass_corners(level, 20, 7, nx, ny)
        got = set(zip(xs.tolist(), ys.tolist(), is_second.tolist(), strict=True))
        want = {(x, y, False) for x, y in first.tolist()}
        want |= {(x, y, True) for x, y in second.tolist()}
        assert got == want and empty == int((~occupied).sum())


def test_coverage_at_least_opencv_orbs(real_frames) -> None:
    ours, orb = ORBExtractor(), cv2.ORB_create(1000)
    for name, image in real_frames.items():
        mine = coverage(ours.extract(image).xy, image.shape)
        theirs = coverage(cv2.KeyPoint_convert(orb.detect(image)), image.shape)
        assert mine >= theirs, name


@pytest.mark.parametrize("name", ["tum", "euroc"])
def test_descriptors_are_rotation_aware(real_frames, name: str) -> None:
    image = real_frames[name]
    h, w = image.shape
    M = cv2.getRotationMatrix2D((w / 2, h / 2), 30, 1.0)
    extractor = ORBExtractor()
    f1, f2 = extractor.extract(image), extractor.extract(cv2.warpAffine(image, M, (w, h)))
    pairs, _ = descriptor_matches(f1.descriptors, f2.descriptors, ratio=0.8)
    pairs = pairs[rotation_consistent(f1.angle[pairs[:, 0]], f2.angle[pairs[:, 1]])]
    error = np.linalg.norm(f1.xy[pairs[:, 0]] @ M[:, :2].T + M[:, 2] - f2.xy[pairs[:, 1]], axis=1)
    assert len(pairs) >= 300
    assert np.mean(error <= 3) >= 0.8


def test_results_are_deterministic(real_frames) -> None:
    a = ORBExtractor().extract(real_frames["kitti"])
    b = ORBExtractor().extract(real_frames["kitti"])
    for field in ("xy", "octave", "angle", "response", "descriptors", "second_pass"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_adaptive_thresholds_follow_the_contrast(real_frames) -> None:
    image = real_frames["tum"]
    high = ORBExtractor(ORBConfig(threshold="adaptive")).extract(image)
    low = ORBExtractor(ORBConfig(threshold="adaptive")).extract(image, contrast_value=0.01)
    assert high.thresholds[0] > 30 and low.thresholds == (21, 1)


def test_flat_and_tiny_images_give_no_features() -> None:
    feats = ORBExtractor().extract(np.full((100, 120), 90, np.uint8))
    assert len(feats) == 0 and feats.descriptors.shape == (0, 32)


@pytest.mark.parametrize(
    "image", [np.zeros((0, 4), np.uint8), np.zeros((50, 50), np.float32), "img.png"]
)
def test_bad_images(image) -> None:
    with pytest.raises(InvalidImageError):
        ORBExtractor().extract(image)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"threshold": "mean"},
        {"n_features": 0},
        {"scale_factor": 1.0},
        {"cell_size": 4},
        {"edge_threshold": 10},
    ],
)
def test_bad_config(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        ORBConfig(**kwargs)


def test_threads_give_identical_results(real_frames) -> None:
    image = real_frames["euroc"]
    a = ORBExtractor(ORBConfig(threads=2)).extract(image)
    b = ORBExtractor().extract(image)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.descriptors, b.descriptors)


def test_keypoints_that_rbrief_drops_are_dropped_with_their_fields(real_frames) -> None:
    """If OpenCV's compute drops keypoints (here: a wider border), every other field still
    belongs to the descriptor it is returned with."""
    image = real_frames["euroc"]
    full = ORBExtractor().extract(image)
    narrow = ORBExtractor()
    narrow._orb = cv2.ORB_create(1000, nlevels=1, edgeThreshold=40, patchSize=31)
    part = narrow.extract(image)
    assert 0 < len(part) < len(full)
    lookup = {
        (x, y, o): i
        for i, ((x, y), o) in enumerate(zip(full.xy.tolist(), full.octave, strict=True))
    }
    rows = [lookup[(x, y, o)] for (x, y), o in zip(part.xy.tolist(), part.octave, strict=True)]
    np.testing.assert_array_equal(part.descriptors, full.descriptors[rows])
    np.testing.assert_array_equal(part.angle, full.angle[rows])
