"""Detections localised in 3-D, merged into defects and scored against the true patches."""

import numpy as np

from aeroinspect.detect.localise import Detection, localise, merge
from aeroinspect.features.frame import StereoFrame
from aeroinspect.features.orb import Features
from aeroinspect.sim.defects import score_defects
from aeroinspect.sim.world import build_world

K = np.array([[376.0, 0, 375.5], [0, 376.0, 239.5], [0, 0, 1]])


def frame_with_points(xy: np.ndarray, depth: np.ndarray) -> StereoFrame:
    n = len(xy)
    zeros = np.zeros(n, np.float32)
    feats = Features(
        xy.astype(np.float32), np.zeros(n, np.int32), np.ones(n, np.float32), zeros, zeros,
        np.zeros((n, 32), np.uint8), np.zeros(n, bool), (20, 7), 0,
    )  # fmt: skip
    pts = np.column_stack(
        [(xy[:, 0] - K[0, 2]) / K[0, 0] * depth, (xy[:, 1] - K[1, 2]) / K[1, 1] * depth, depth]
    )
    return StereoFrame(0, 0.0, feats, pts)


def test_localise_back_projects_the_box_centre_at_the_stereo_depth() -> None:
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(300, 450, 40), rng.uniform(200, 280, 40)])
    frame = frame_with_points(xy, np.full(40, 1.5))
    T_wc = np.eye(4)
    T_wc[:3, 3] = [1.0, 2.0, 3.0]
    pos, width = localise((300, 200, 452, 280), frame, K, T_wc)
    expected = np.array([(376 - 375.5) / 376 * 1.5, (240 - 239.5) / 376 * 1.5, 1.5])
    expected += np.array([1.0, 2.0, 3.0])
    assert np.allclose(pos, expected, atol=1e-9) and abs(width - 152 / 376 * 1.5) < 1e-9
    assert localise((0, 0, 50, 50), frame, K, T_wc) == (None, None)  # no depth inside
    assert localise((300, 200, 452, 280), frame, K, None) == (None, None)  # no pose


def test_merge_and_score_against_the_true_patches() -> None:
    patches = build_world().patches
    a, b = patches[0].centre, patches[1].centre
    dets = [
        Detection(0, 0.0, patches[0].kind, 0.9, (0, 0, 1, 1), a + np.array([0.05, 0, 0]), 0.2),
        Detection(5, 0.2, patches[0].kind, 0.6, (0, 0, 1, 1), a - np.array([0.05, 0, 0]), 0.2),
        Detection(9, 0.4, "bar", 0.5, (0, 0, 1, 1), b + np.array([0.0, 0.1, 0]), 0.3),
        Detection(9, 0.4, "bar", 0.5, (0, 0, 1, 1), None, None),  # not localised: ignored
    ]
    defects = merge(dets)
    assert len(defects) == 2 and defects[0].detections == 2
    assert np.allclose(defects[0].position, a)
    scores = score_defects(defects, patches, seen={0, 1, 2})
    assert scores["patches_found"] == 2 and abs(scores["found_share"] - 2 / 3) < 1e-12
    assert abs(scores["position_error_mean_m"] - 0.05) < 1e-9
    assert scores["unmatched_defects"] == 0
