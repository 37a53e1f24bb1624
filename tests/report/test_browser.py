"""The HTML reports in a real browser: headless Chromium (the ``browser`` fixture) loads a
report and a page script counts the images that decoded."""

import re
from pathlib import Path

import numpy as np

from aeroinspect.detect.localise import Defect
from aeroinspect.report.flight import defect_figure, html_report, image_strip
from aeroinspect.sim.defects import crop
from aeroinspect.sim.world import build_world


def test_every_image_of_a_report_decodes_in_chromium(browser, tmp_path: Path) -> None:
    world = build_world()
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (480, 752, 3), dtype=np.uint8)
    defects = [
        Defect(p.kind, p.centre + 0.02, 0.12, 0.8, 5, 10 * i, (100, 100, 180, 160),
               confidence=0.9, height_m=0.1, frames=[10 * i, 10 * i + 5])
        for i, p in enumerate(world.patches[:3])
    ]  # fmt: skip
    images = {
        "defect_map": defect_figure(world.patches, {0, 1, 2}, defects, (7.0, 1.25)),
        "strongest_detections": image_strip([frame, frame]),
    }
    import cv2

    rows = [
        {"id": k, "class": d.kind, "confidence": d.confidence, "size_cm": "12 × 10",
         "thumbnail": cv2.imencode(".png", crop(frame, d.best_box))[1].tobytes()}
        for k, d in enumerate(defects, 1)
    ]  # fmt: skip
    summary = {"detection_map50": 0.06479287292950142, "defects_found_share": 0.5,
               "detection_ap50_per_class": {"nubby": 0.1234567, "bar": None}}  # fmt: skip
    page = tmp_path / "report.html"
    page.write_text(html_report("test report", summary, images, rows))
    count, decoded, dom = browser(page)
    assert count == 2 + 3 and decoded == count
    # what the reader sees: rounded numbers with per cent, per-class AP as a table
    assert "0.065" in dom and "0.0647928" not in dom and "50.0 %" in dom
    assert re.search(r"<th>nubby</th><td>0.123</td>", dom)


def test_a_broken_image_is_caught(browser, tmp_path: Path) -> None:
    """The probe can fail: an image that does not decode is not counted."""
    page = tmp_path / "report.html"
    page.write_text(html_report("broken", {}, {"bad": b"not a png"}))
    count, decoded, _ = browser(page)
    assert count == 1 and decoded == 0


def test_a_re_inspection_page_decodes_in_chromium(browser, tmp_path: Path, run) -> None:
    """`report compare`'s page: both views of every pair, one of a new or gone defect."""
    import json

    import cv2

    for name, xs in (("a", (1.0, 2.0)), ("b", (1.02, 3.0))):
        root = tmp_path / name
        (root / "crops").mkdir(parents=True)
        defects = [{"class": "nubby", "position": [x, 0.0, -1.2], "width_m": 0.1} for x in xs]
        (root / "defects.json").write_text(json.dumps({"defects": defects}))
        for k in (1, 2):
            cv2.imwrite(str(root / "crops" / f"defect_{k}.png"), np.full((20, 20, 3), 99, np.uint8))
    assert run("report", "compare", tmp_path / "a", tmp_path / "b").code == 0
    count, decoded, dom = browser(tmp_path / "b" / "compare.html")
    assert count == 4 and decoded == count  # unchanged: 2; new: 1; gone: 1
    assert "unchanged" in dom and "gone" in dom
