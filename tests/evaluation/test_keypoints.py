"""The HPatches protocol: hand-made cases with known answers, real pairs, bad input."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.errors import InputError
from aeroinspect.evaluation.keypoints import (
    Pair,
    evaluate,
    generated_pairs,
    homography_pairs,
    matching,
    opencv_detector,
    repeatability,
)


def shift(dx: float, dy: float) -> np.ndarray:
    return np.array([[1, 0, dx], [0, 1, dy], [0, 0, 1.0]])


def test_repeatability_counts_points_seen_by_both() -> None:
    xa = np.array([[10.0, 10.0], [100.0, 50.0], [200.0, 100.0], [316.0, 230.0]])
    H = shift(5, 0)
    xb = np.array([[15.0, 10.0], [106.0, 50.0], [260.0, 20.0]])  # 0 px, 1 px, none
    rep, mle = repeatability(xa, xb, H)
    # a's last point leaves the image (x 321) after the shift; b's three map back inside
    assert np.isclose(rep, (2 + 2) / (3 + 3)) and np.isclose(mle, (0 + 1 + 0 + 1) / 4)


def test_perfect_descriptors_match_and_recover_the_homography() -> None:
    rng = np.random.default_rng(0)
    xa = rng.uniform(20, 220, (50, 2))
    H = shift(3.0, -2.0)
    xb = xa + np.array([3.0, -2.0])
    desc = rng.normal(size=(50, 16)).astype(np.float32)
    m = matching(xa, desc, xb, desc, H)
    assert m["map"] == 1.0 and m["matching_score"] == 1.0 and m["corner_error"] < 1e-6
    shuffled = matching(xa, desc, xb, desc[rng.permutation(50)], H)
    assert shuffled["matching_score"] < 0.2


def test_orb_on_an_identity_pair_is_perfect() -> None:
    image = inspection_scene(240, 320, seed=1)
    r = evaluate(opencv_detector("orb"), [Pair("same", image, image, np.eye(3))])
    assert r["repeatability"] == 1.0 and r["mle"] == 0.0 and r["homography@1"] == 1.0


def test_generated_pairs_follow_their_homography(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), inspection_scene(480, 640, seed=2))
    pairs = list(generated_pairs([tmp_path / "a.png"], per_image=3))
    assert len(pairs) == 3 and all(p.a.shape == (240, 320) for p in pairs)
    r = evaluate(opencv_detector("sift"), pairs)
    assert r["repeatability"] > 0.3 and r["homography@5"] > 0.5


def test_evd_pairs_load_with_scaled_homographies(shared_data: Path) -> None:
    pairs = list(homography_pairs(shared_data / "evd_homography_pairs"))
    assert len(pairs) >= 4 and all(p.b.shape == (240, 320) for p in pairs)
    # the resized homography still maps image 1 onto image 2: warp and compare
    p = (
        next(q for q in pairs if q.name == "graf")
        if any(q.name == "graf" for q in pairs)
        else pairs[0]
    )
    warped = cv2.warpPerspective(p.a, p.H, (320, 240))
    seen = cv2.warpPerspective(np.ones_like(p.a), p.H, (320, 240)) > 0
    ncc = np.corrcoef(warped[seen].astype(float), p.b[seen].astype(float))[0, 1]
    assert ncc > 0.5


def test_bad_folders(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="homography files"):
        list(homography_pairs(tmp_path))
