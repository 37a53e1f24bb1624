"""The comparison figure."""

from pathlib import Path

import cv2
import numpy as np

from aeroinspect.report.enhance import comparison_figure


def test_figure_has_one_column_per_method(tmp_path: Path, textured: np.ndarray) -> None:
    two = tmp_path / "two.png"
    four = tmp_path / "four.png"
    comparison_figure({"a": textured, "b": 255 - textured}, two)
    comparison_figure({k: textured for k in "abcd"}, four, title="t")
    w2, w4 = cv2.imread(str(two)).shape[1], cv2.imread(str(four)).shape[1]
    assert 1.8 < w4 / w2 < 2.2
