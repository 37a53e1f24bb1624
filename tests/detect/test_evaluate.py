"""mAP@0.5 through pycocotools, and COCO's ignore (crowd) regions."""

import pytest
import torch

from aeroinspect.detect.evaluate import Evaluator


def _map(preds, gts, ignore=None) -> float:
    ev = Evaluator(("rust",))
    ev.update([torch.tensor(preds, dtype=torch.float32).reshape(-1, 6)],
              [torch.tensor(gts, dtype=torch.float32).reshape(-1, 5)],
              None if ignore is None else [torch.tensor(ignore)])  # fmt: skip
    return ev.result().map50


BIG = [0, 10, 10, 110, 110]
SMALL = [0, 200, 200, 206, 205]


def test_a_missed_box_halves_ap_unless_ignored():
    found = [[10, 10, 110, 110, 0.9, 0]]
    assert _map(found, [BIG]) == pytest.approx(1.0)
    assert _map(found, [BIG, SMALL]) == pytest.approx(0.5, abs=0.02)
    assert _map(found, [BIG, SMALL], [False, True]) == pytest.approx(1.0)


def test_a_detection_on_an_ignored_box_is_no_false_positive():
    # the stronger detection lies on the ignored box: counted, it would come first as wrong
    dets = [[200, 200, 206, 205, 0.95, 0], [10, 10, 110, 110, 0.9, 0]]
    assert _map(dets, [BIG, SMALL], [False, True]) == pytest.approx(1.0)
    wrong = [[300, 300, 340, 340, 0.95, 0], [10, 10, 110, 110, 0.9, 0]]
    assert _map(wrong, [BIG, SMALL], [False, True]) == pytest.approx(0.5, abs=0.02)


def test_ap_by_coco_area():
    ev = Evaluator(("rust",))
    ev.update([torch.tensor([[10, 10, 110, 110, 0.9, 0]], dtype=torch.float32)],
              [torch.tensor([BIG, [0, 200, 200, 220, 220]], dtype=torch.float32)])  # fmt: skip
    sizes = ev.result().by_size
    assert sizes["large"] == pytest.approx(1.0) and sizes["small"] == pytest.approx(0.0)
    assert sizes["medium"] == -1.0  # no box of that area
