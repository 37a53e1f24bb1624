"""Defects scored against the true patches (placing and fusing them: test_fusion.py)."""

import numpy as np

from aeroinspect.detect.localise import Detection, merge
from aeroinspect.sim.defects import score_defects
from aeroinspect.sim.world import build_world


def test_merge_and_score_against_the_true_patches() -> None:
    """Every defect is scored; one seen in fewer than three frames is unconfirmed (a
    candidate the report lists apart), counted and marked on its patch's row."""
    patches = build_world().patches
    a, b = patches[0].centre, patches[1].centre
    dets = [
        Detection(f, 0.1 * f, patches[0].kind, 0.9 - 0.1 * k, (0, 0, 1, 1),
                  a + np.array([0.05 * (-1) ** k, 0, 0]), 0.2)
        for k, f in enumerate((0, 5, 10, 15))
    ] + [
        Detection(9, 0.4, "bar", 0.5, (0, 0, 1, 1), b + np.array([0.0, 0.1, 0]), 0.3),
        Detection(14, 0.7, "bar", 0.5, (0, 0, 1, 1), b + np.array([0.0, 0.1, 0]), 0.3),
        Detection(9, 0.4, "bar", 0.5, (0, 0, 1, 1), None, None),  # not localised: ignored
    ]  # fmt: skip
    defects = merge(dets)
    assert len(defects) == 2 and defects[0].detections == 4
    assert np.allclose(defects[0].position, a)
    assert defects[0].confirmed and not defects[1].confirmed  # 4 frames, 2 frames
    scores = score_defects(defects, patches, seen={0, 1, 2})
    assert scores["patches_found"] == 2 and abs(scores["found_share"] - 2 / 3) < 1e-12
    assert abs(scores["position_error_mean_m"] - 0.05) < 1e-9
    assert scores["unmatched_defects"] == 0 and scores["unconfirmed"] == 1
    rows = {r["patch"]: r for r in scores["per_patch"]}
    assert rows[patches[0].name]["confirmed"] and not rows[patches[1].name]["confirmed"]
    assert rows[patches[2].name] == {"patch": patches[2].name, "kind": patches[2].kind,
                                     "found": False}  # fmt: skip
    # a flight whose detector runs seldom may confirm on fewer frames
    assert all(d.confirmed for d in merge(dets, confirm_frames=2))
