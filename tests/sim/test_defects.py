"""Defects scored against the true patches (placing and fusing them: test_fusion.py)."""

import numpy as np

from aeroinspect.detect.localise import Detection, merge
from aeroinspect.sim.defects import score_defects
from aeroinspect.sim.world import build_world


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
