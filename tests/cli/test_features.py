"""``aeroinspect features extract`` and ``features stereo``."""

import json
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.datasets.media import write_image
from aeroinspect.datasets.synthetic import inspection_scene


def test_extract_draws_and_counts(run, tmp_path: Path) -> None:
    write_image(tmp_path / "in" / "a.png", inspection_scene(240, 320, seed=1))
    write_image(tmp_path / "in" / "b.png", inspection_scene(240, 320, seed=2))
    result = run(
        "features",
        "extract",
        tmp_path / "in",
        "-o",
        tmp_path / "out",
        "--frontend",
        "afe",
        "-n",
        "300",
        "--json",
        tmp_path / "f.json",
    )
    assert result.code == 0, result.err
    assert cv2.imread(str(tmp_path / "out" / "a_keypoints.png")).shape == (240, 320, 3)
    report = json.loads((tmp_path / "f.json").read_text())
    assert report["frontend"] == {"name": "afe", "enhancer": "afe", "threshold": "adaptive",
                                  "detector": "orb"}  # fmt: skip
    for row in report["images"]:
        assert 0 < row["keypoints"] <= 300 and sum(row["per_octave"]) == row["keypoints"]
        assert row["thresholds"][0] > 20


def test_stereo_counts_matches(run, tmp_path: Path) -> None:
    left = inspection_scene(240, 320, seed=3)
    right = cv2.warpAffine(
        left, np.float32([[1, 0, -6], [0, 1, 0]]), (320, 240), borderMode=cv2.BORDER_REFLECT
    )
    write_image(tmp_path / "l.png", left)
    write_image(tmp_path / "r.png", right)
    result = run(
        "features",
        "stereo",
        tmp_path / "l.png",
        tmp_path / "r.png",
        "-o",
        tmp_path / "m.png",
        "--json",
        tmp_path / "s.json",
        "--threshold",
        "adaptive",
    )
    assert result.code == 0, result.err
    report = json.loads((tmp_path / "s.json").read_text())
    assert report["good_matches"] > 100 and abs(report["median_disparity"] - 6) < 0.3
    assert "good matches" in result.out
    assert cv2.imread(str(tmp_path / "m.png")).shape == (240, 640, 3)


def test_bad_input(run, tmp_path: Path) -> None:
    write_image(tmp_path / "l.png", inspection_scene(100, 120))
    write_image(tmp_path / "r.png", inspection_scene(100, 130))
    for args, match in [
        (["stereo", tmp_path / "l.png", tmp_path / "r.png"], "differ in size"),
        (["stereo", tmp_path / "l.png", tmp_path / "x.png"], "no such file"),
        (
            ["extract", tmp_path / "l.png", "-o", tmp_path / "o", "--frontend", "sift"],
            "unknown front end",
        ),
        (["extract", tmp_path / "l.png", "-o", tmp_path / "o", "--threshold", "mean"], "threshold"),
        (
            ["extract", tmp_path / "l.png", "-o", tmp_path / "o", "--enhance", "retinex"],
            "unknown enhancement",
        ),
    ]:
        result = run("features", *args)
        assert result.code == 2, args
        assert result.err.count("\n") == 1 and match in result.err, result.err
    assert not (tmp_path / "o").exists()
