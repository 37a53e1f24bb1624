"""The numba kernels: ORB's orientation as OpenCV computes it; the second FAST pass's
blanking; the stereo SAD step; the projection search's neighbours and Hamming distances."""

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from aeroinspect.features._kernels import (
    blank_outside,
    centroid_angles,
    disc_half_widths,
    fast_scores,
    paired_hamming,
    pairs_within,
    sad_refine,
    unique_best_matches,
)


def test_disc_is_symmetric() -> None:
    umax = disc_half_widths(15)
    assert umax[0] == 15 and umax[15] == 3
    disc = {(u, v) for v in range(-15, 16) for u in range(-umax[abs(v)], umax[abs(v)] + 1)}
    assert disc == {(v, u) for u, v in disc}  # unchanged by a 90° rotation


def test_angles_equal_opencv_orb(real_frames) -> None:
    image = real_frames["tum"]
    kps = [k for k in cv2.ORB_create(500).detect(image) if k.octave == 0]
    xy = np.rint(cv2.KeyPoint_convert(kps)).astype(np.int32)
    padded = cv2.copyMakeBorder(image, 15, 15, 15, 15, cv2.BORDER_REFLECT_101)
    ours = centroid_angles(padded, 15, xy[:, 0].copy(), xy[:, 1].copy(), disc_half_widths(15))
    diff = np.abs((ours - np.array([k.angle for k in kps]) + 180) % 360 - 180)
    assert len(kps) > 50 and diff.max() < 0.05


def test_angle_of_a_bright_right_half_is_zero() -> None:
    image = np.zeros((41, 41), np.uint8)
    image[:, 21:] = 200
    padded = cv2.copyMakeBorder(image, 15, 15, 15, 15, cv2.BORDER_REFLECT_101)
    angle = centroid_angles(
        padded, 15, np.array([20], np.int32), np.array([20], np.int32), disc_half_widths(15)
    )
    assert abs(angle[0]) < 1e-3 or abs(angle[0] - 360) < 1e-3


@pytest.mark.parametrize("threshold", [5, 20, 60])
def test_fast_scores_equal_opencvs_responses(real_frames, threshold: int) -> None:
    for image in real_frames.values():
        kps = cv2.FastFeatureDetector_create(threshold, True).detect(image)
        xy = np.asarray(cv2.KeyPoint_convert(kps)).astype(np.int32)
        got = fast_scores(image, xy[:, 0].copy(), xy[:, 1].copy())
        assert len(kps) > 50
        np.testing.assert_array_equal(got, [k.response for k in kps])


def test_pairs_within_is_a_ball_query_with_a_radius_per_point(rng: np.random.Generator) -> None:
    """The grid search gives exactly the KD-tree's pairs (ball at the largest radius, then
    each point's own radius), in the same order; centres off the points' box included."""
    xy = rng.uniform(0, 700, (800, 2))
    reach = 7.0 * 1.2 ** rng.integers(0, 8, 800)
    centres = rng.uniform(-40, 740, (500, 2))
    balls = cKDTree(xy).query_ball_point(centres, r=float(reach.max()))
    pi = np.repeat(np.arange(len(centres)), [len(b) for b in balls])
    ki = np.concatenate([np.array(b, np.int64) for b in balls])
    near = np.linalg.norm(xy[ki] - centres[pi], axis=1) <= reach[ki]
    got_i, got_k = pairs_within(centres, xy, reach, float(reach.max()))
    assert len(got_i) > 300
    assert np.array_equal(got_i, pi[near]) and np.array_equal(got_k, ki[near])
    assert [len(a) for a in pairs_within(centres[:0], xy, reach, 30.0)] == [0, 0]


def _unique_best_reference(pi, ki, dist, octave, max_dist, ratio):
    """The projection search's choice as it was written in NumPy before it was compiled
    (sorts and masks): best per point with the same-octave ratio test, then the best
    point per keypoint."""
    order = np.lexsort((dist, pi))  # best candidate per point first
    pi, ki, dist = pi[order], ki[order], dist[order]
    first = np.ones(len(pi), bool)
    first[1:] = pi[1:] != pi[:-1]
    starts = np.flatnonzero(first)
    second = np.full(len(starts), np.inf)
    nxt = np.minimum(starts + 1, len(pi) - 1)
    has_second = (starts + 1 < len(pi)) & ~first[nxt] & (octave[ki[nxt]] == octave[ki[starts]])
    second[has_second] = dist[nxt[has_second]]
    pi, ki, dist = pi[starts], ki[starts], dist[starts]
    good = (dist <= max_dist) & (dist < ratio * second)
    pi, ki, dist = pi[good], ki[good], dist[good]
    order = np.lexsort((dist, ki))  # then one point per keypoint
    first = np.ones(len(order), bool)
    first[1:] = ki[order][1:] != ki[order][:-1]
    return pi[order][first], ki[order][first]


@pytest.mark.parametrize("levels", [1, 8])
def test_unique_best_matches_is_the_numpy_choice(rng: np.random.Generator, levels: int) -> None:
    """On candidates from the ball query with small integer distances (many ties, as
    Hamming distances have), the compiled choice is the sort-and-mask one, pair for pair
    and in the same order (keypoint ascending)."""
    xy = rng.uniform(0, 300, (400, 2))
    octave = rng.integers(0, levels, 400).astype(np.int32)
    reach = 7.0 * 1.2 ** octave.astype(np.float64)
    centres = rng.uniform(0, 300, (300, 2))
    pi, ki = pairs_within(centres, xy, reach, float(reach.max()))
    for spread in (4, 40, 120):
        dist = rng.integers(0, spread, len(pi)).astype(np.float64)
        want = _unique_best_reference(pi, ki, dist, octave, 30.0, 0.8)
        got = unique_best_matches(pi, ki, dist, octave, len(xy), 30.0, 0.8)
        assert len(want[0]) > 20
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
    none = unique_best_matches(pi[:0], ki[:0], np.zeros(0), octave, len(xy), 30.0, 0.8)
    assert [len(a) for a in none] == [0, 0]


def test_paired_hamming_counts_the_differing_bits(rng: np.random.Generator) -> None:
    a = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    b[0] = a[0]
    b[1] = ~a[1]
    got = paired_hamming(a.view(np.uint64), b.view(np.uint64))
    assert np.array_equal(got, np.unpackbits(a ^ b, axis=1).sum(axis=1))
    assert got[0] == 0 and got[1] == 256


def test_blanking_keeps_exactly_the_pixels_near_flagged_cells() -> None:
    """Against the definition: a pixel survives iff some pixel of a flagged cell lies
    within ``reach`` px (Chebyshev), on grids of many shapes."""
    rng = np.random.default_rng(0)
    for _ in range(60):
        h, w = (int(v) for v in rng.integers(20, 300, 2))
        nx, ny = max(1, round(w / 30)), max(1, round(h / 30))
        image = rng.integers(1, 256, (h, w), dtype=np.uint8)
        flagged = rng.random((ny, nx)) < rng.random()
        ys, xs = np.mgrid[0:h, 0:w]
        in_flagged = flagged[ys * ny // h, xs * nx // w].astype(np.uint8)
        near = cv2.dilate(in_flagged, np.ones((9, 9), np.uint8)).astype(bool)
        assert np.array_equal(blank_outside(image, flagged, 4), np.where(near, image, 0))


def test_sad_finds_a_known_subpixel_shift() -> None:
    """A smooth texture shifted by 3.3 px: the refined column lands within 0.2 px (the
    parabola fit's pixel-locking bias is ~0.1); a
    window over the image edge or a search that would leave it is flagged invalid."""
    rng = np.random.default_rng(1)
    base = cv2.GaussianBlur(rng.random((60, 400)).astype(np.float32) * 255, (0, 0), 2.0)
    shift = 3.3
    grid = np.arange(400, dtype=np.float32)
    right = np.stack([np.interp(grid + shift, grid, row) for row in base]).astype(np.float32)
    xl = np.array([100, 200, 300, 3, 394], np.int64)  # 394: the search would leave it
    yl = np.full(5, 30, np.int64)
    xr = xl - 3
    ur, sad, ok = sad_refine(base, right, xl, yl, xr, 5, 5)
    assert ok[:3].all() and not ok[3:].any()
    assert np.abs(ur[:3] - (xl[:3] - shift)).max() < 0.2
    assert (sad[:3] >= 0).all() and (sad[:3] < 2.0).all()
