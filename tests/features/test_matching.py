"""Descriptor matching (Hamming, and the angle of learned descriptors on the same scale), the
rotation check and stereo matching."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.euroc import EurocStereo
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.enhance.registry import enhance
from aeroinspect.errors import ConfigError
from aeroinspect.features import (
    FRONTENDS,
    ORBExtractor,
    descriptor_distances,
    descriptor_matches,
    descriptor_neighbours,
    hamming_matrix,
    make_runner,
    rotation_consistent,
    row_distances,
    stereo_match,
)
from aeroinspect.features._kernels import (
    nearest_per_row,
    stereo_row_nearest,
    stereo_row_pairs,
)


def test_hamming_matrix_is_exact(rng: np.random.Generator) -> None:
    a = rng.integers(0, 256, (20, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (30, 32), dtype=np.uint8)
    brute = np.array([[np.unpackbits(x ^ y).sum() for y in b] for x in a])
    np.testing.assert_array_equal(hamming_matrix(a, b), brute)


def test_ratio_and_mutual_tests(rng: np.random.Generator) -> None:
    b = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    a = b[:10].copy()
    a[:, 0] ^= 1  # one bit off their originals: unambiguous matches
    a = np.vstack([a, rng.integers(0, 256, (5, 32), dtype=np.uint8)])  # 5 without a partner
    pairs, dist = descriptor_matches(a, b, ratio=0.8, mutual=True)
    assert pairs.tolist() == [[i, i] for i in range(10)] and (dist == 1).all()


def test_learned_descriptors_are_compared_by_angle_on_the_hamming_scale() -> None:
    e = np.eye(4, dtype=np.float32)
    d = descriptor_distances(e[:2], np.vstack([e[0], e[1], -e[0]]))
    np.testing.assert_allclose(d, [[0, 128, 256], [128, 0, 128]], atol=1e-3)
    tilt = np.array([[np.cos(0.3), np.sin(0.3), 0, 0]], np.float32)  # 0.3 rad from e0
    assert descriptor_distances(e[:1], tilt)[0, 0] == pytest.approx(256 * 0.3 / np.pi, abs=0.05)
    np.testing.assert_allclose(row_distances(e[:2], e[[0, 2]]), [0, 128], atol=1e-3)
    bits = np.random.default_rng(1).integers(0, 256, (3, 32), dtype=np.uint8)
    np.testing.assert_array_equal(descriptor_distances(bits, bits), hamming_matrix(bits, bits))


def test_learned_descriptors_match_with_the_ratio_and_mutual_tests(rng) -> None:
    b = rng.normal(size=(50, 64)).astype(np.float32)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    a = b[:10] + 0.05 * rng.normal(size=(10, 64)).astype(np.float32)
    a = np.vstack([a, rng.normal(size=(5, 64)).astype(np.float32)])
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    pairs, dist = descriptor_matches(a, b, ratio=0.8, mutual=True)
    assert pairs.tolist() == [[i, i] for i in range(10)]
    assert (dist < 45).all()  # about 20° apart; unrelated 64-d vectors sit near 128
    pairs, _ = descriptor_matches(a, b, ratio=0.8, max_distance=1.0)
    assert len(pairs) == 0


def test_neighbours_are_the_k_nearest_within_the_distance(rng: np.random.Generator) -> None:
    train = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    query = train[[3, 7]].copy()
    query[1, :4] ^= 0xFF  # 32 bits from row 7
    pairs, dist = descriptor_neighbours(query, train, 3)
    full = hamming_matrix(query, train)
    for q in range(2):
        assert sorted(dist[pairs[:, 0] == q]) == sorted(np.sort(full[q])[:3])
    nearest = [pairs[pairs[:, 0] == q][np.argmin(dist[pairs[:, 0] == q]), 1] for q in range(2)]
    assert nearest == [3, 7]
    close, d = descriptor_neighbours(query, train, 3, max_distance=40)
    assert (d <= 40).all() and {tuple(p) for p in close} == {(0, 3), (1, 7)}
    unit = rng.normal(size=(20, 8)).astype(np.float32)
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    pairs, dist = descriptor_neighbours(unit[:2], unit, 2)
    assert len(pairs) == 4 and np.allclose(np.sort(dist)[:2], 0.0, atol=0.5)
    assert descriptor_neighbours(query[:0], train, 3)[0].shape == (0, 2)


def test_rotation_histogram_keeps_the_dominant_rotation() -> None:
    a1 = np.array([10.0] * 20 + [0.0] + [50.0] * 3)
    a2 = np.array([340.0] * 20 + [180.0] + [0.0] * 3)  # 20 at +30°, 1 at 180°, 3 at 50°
    keep = rotation_consistent(a1, a2)
    assert keep[:20].all()
    assert not keep[20]  # a bin under 10 % of the largest is dropped
    assert keep[21:].all()  # one at 15 % counts as the second mode


def test_stereo_recovers_a_known_disparity() -> None:
    left = inspection_scene(240, 320, seed=4)
    shift = 9.4
    right = cv2.warpAffine(
        left, np.float32([[1, 0, -shift], [0, 1, 0]]), (320, 240), borderMode=cv2.BORDER_REFLECT
    )
    extractor = ORBExtractor()
    fl, fr = extractor.extract(left), extractor.extract(right)
    matches = stereo_match(fl, fr, left, right, extractor, max_disparity=40)
    inside = fl.xy[matches.left, 0] > 30
    assert inside.sum() > 100
    # SAD + parabola has the usual pull towards whole pixels: a few tenths at worst
    assert np.median(np.abs(matches.disparity[inside] - shift)) < 0.35
    assert np.mean(np.abs(matches.disparity[inside] - shift) < 1.0) > 0.9


def test_stereo_disparity_is_sub_pixel_at_every_octave() -> None:
    """A keypoint found above octave 0 sits at a fractional full-resolution column; its
    disparity is measured from the centre of the patch the SAD matched, not from that
    column (which put up to ±0.5 px into every such disparity)."""
    left = inspection_scene(240, 320, seed=4)
    shift = 6  # whole pixels: the right image is exact, no interpolation blur
    right = np.zeros_like(left)
    right[:, :-shift] = left[:, shift:]
    extractor = ORBExtractor()
    fl, fr = extractor.extract(left), extractor.extract(right)
    matches = stereo_match(fl, fr, left, right, extractor, max_disparity=40)
    octave = fl.octave[matches.left]
    inside = fl.xy[matches.left, 0] > 30
    error = np.abs(matches.disparity - shift)
    for level in range(1, 4):
        chosen = inside & (octave == level)
        assert chosen.sum() > 50
        assert np.median(error[chosen]) < 0.1, level


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stereo_holds_on_a_dark_noisy_pair(seed: int) -> None:
    """A textured scene at 8 % contrast on a dark floor, shifted by a known sub-pixel
    disparity (exactly, in the Fourier domain), sensor noise σ 2 grey levels added before
    the AFE enhancement multiplies it. Zero-mean SAD on smoothed levels: 12–17 % of
    disparities off by more than 1 px, median error 0.20–0.22 px; ORB-SLAM's
    centre-pixel SAD gave 32–44 % and 0.59–0.68 px."""
    rng = np.random.default_rng(seed)
    scene = inspection_scene(240, 320, seed=seed).astype(np.float64)
    shift = 6.3
    spectrum = np.fft.fft2(scene) * np.exp(2j * np.pi * np.fft.fftfreq(320) * shift)[None, :]
    dark = [8 + 0.08 * scene, 8 + 0.08 * np.real(np.fft.ifft2(spectrum))]
    left, right = (
        enhance(np.clip(np.rint(x + rng.normal(0, 2.0, x.shape)), 0, 255).astype(np.uint8), "afe")
        for x in dark
    )
    extractor = ORBExtractor()
    fl, fr = extractor.extract(left), extractor.extract(right)
    matches = stereo_match(fl, fr, left, right, extractor, max_disparity=40)
    x = fl.xy[matches.left, 0]
    error = np.abs(matches.disparity - shift)[(x > 30) & (x < 290)]
    assert len(error) > 150
    assert np.mean(error > 1.0) <= 0.25
    assert np.median(error) <= 0.3


def test_stereo_refuses_mismatched_sizes() -> None:
    extractor = ORBExtractor()
    a, b = inspection_scene(100, 120), inspection_scene(100, 130)
    with pytest.raises(ConfigError, match="differ in size"):
        stereo_match(extractor.extract(a), extractor.extract(b), a, b, extractor)


@pytest.mark.slow
def test_euroc_disparities_agree_with_sgbm(shared_data: Path) -> None:
    """Acceptance: ≥ 90 % of our matches within 1 px of StereoSGBM where it is valid."""
    pairs = EurocStereo.open(shared_data / "euroc_v101_micro")
    extractor = ORBExtractor()
    sgbm = cv2.StereoSGBM_create(
        0,
        128,
        5,
        P1=8 * 25,
        P2=32 * 25,
        uniquenessRatio=15,
        disp12MaxDiff=1,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    agree = valid = 0
    for i in range(len(pairs)):
        left, right = pairs.pair(i)
        fl, fr = extractor.extract(left), extractor.extract(right)
        matches = stereo_match(fl, fr, left, right, extractor)
        reference = sgbm.compute(left, right).astype(np.float32) / 16.0
        xy = np.rint(fl.xy[matches.left]).astype(int)
        ref = reference[xy[:, 1], xy[:, 0]]
        ok = ref > 0
        agree += int((np.abs(ref[ok] - matches.disparity[ok]) <= 1.0).sum())
        valid += int(ok.sum())
    assert valid > 50 * 250
    assert agree / valid >= 0.90


def _dense_row_match(left, right, min_d: float, max_d: float):
    """The definition the compiled candidates must meet: every left × right pair, masked."""
    dist = descriptor_distances(left.descriptors, right.descriptors).astype(np.float64)
    dy = np.abs(left.xy[:, None, 1] - right.xy[None, :, 1])
    disparity = left.xy[:, None, 0] - right.xy[None, :, 0]
    allowed = (
        (dy <= 2.0 * right.scale[None, :])
        & (np.abs(left.octave[:, None].astype(int) - right.octave[None, :]) <= 1)
        & (disparity >= np.float32(min_d))
        & (disparity <= np.float32(max_d))
    )
    dist = np.where(allowed, dist, np.inf)
    best = np.argmin(dist, axis=1)
    return np.where(np.isfinite(dist.min(axis=1)), best, -1), dist.min(axis=1), allowed


@pytest.mark.parametrize("frontend", ["orb", "afe", "learned"])
def test_row_bucket_candidates_equal_the_dense_search(shared_data: Path, frontend) -> None:
    """On EuRoC pairs (as taken, and darkened ×0.1) each left keypoint's compiled
    candidates are exactly the allowed pairs of the dense definition, and its best right
    keypoint the same (the lowest index on a tie); for binary descriptors also that of the
    one-pass kernel."""
    pairs = EurocStereo.open(shared_data / "euroc_v101_micro")
    runner = make_runner(FRONTENDS[frontend])
    for i, gain in ((0, 1.0), (25, 0.1)):
        left, right = (np.clip(im * gain, 0, 255).astype(np.uint8) for im in pairs.pair(i))
        (_, fl), (_, fr) = runner(left), runner(right)
        li, ri = stereo_row_pairs(
            fl.xy[:, 0], fl.xy[:, 1], fl.octave.astype(np.int64),
            fr.xy[:, 0], fr.xy[:, 1], fr.scale.astype(np.float32), fr.octave.astype(np.int64),
            np.float32(0.0), np.float32(128.0),
        )  # fmt: skip
        want_best, want_dist, allowed = _dense_row_match(fl, fr, 0.0, 128.0)
        assert len(li) > len(fl)  # a real test: more candidates than keypoints
        assert np.array_equal(np.stack([li, ri], 1), np.argwhere(allowed))
        dist = row_distances(fl.descriptors[li], fr.descriptors[ri]).astype(np.float64)
        best, best_dist = nearest_per_row(li, ri, dist, len(fl))
        tol = 0 if frontend != "learned" else 1e-3  # einsum against a BLAS product
        finite = np.isfinite(want_dist)
        assert (np.abs(best_dist[finite] - want_dist[finite]) <= tol).all()
        assert (best[~finite] == -1).all() and np.isinf(best_dist[~finite]).all()
        if frontend != "learned":
            assert np.array_equal(best, want_best)
            words = [np.ascontiguousarray(f.descriptors).view(np.uint64) for f in (fl, fr)]
            fused = stereo_row_nearest(
                fl.xy[:, 0], fl.xy[:, 1], fl.octave.astype(np.int64), words[0],
                fr.xy[:, 0], fr.xy[:, 1], fr.scale.astype(np.float32), fr.octave.astype(np.int64),
                words[1], np.float32(0.0), np.float32(128.0),
            )  # fmt: skip
            assert np.array_equal(fused[0], best) and np.array_equal(fused[1], best_dist)
