"""Re-inspection (issue 23): two inspections' defects paired by position and called new,
grown, unchanged or gone; the page and JSON of `report compare`; bad folders refused."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.errors import InputError
from aeroinspect.report.compare import compare, load_inspection
from aeroinspect.sim.world import PatchSpec, VesselConfig, patch_layout


def _defect(x: float, y: float, size: float, kind: str = "nubby") -> dict:
    return {"class": kind, "position": [x, y, -1.2], "width_m": size, "height_m": 0.8 * size,
            "confidence": 0.9, "frames": [3, 4, 5], "best_frame": 4}  # fmt: skip


def _inspection(root: Path, defects: list[dict], crops: bool = True) -> Path:
    root.mkdir(parents=True)
    (root / "defects.json").write_text(json.dumps({"defects": defects, "patches": []}))
    if crops:
        (root / "crops").mkdir()
        for k in range(1, len(defects) + 1):
            cv2.imwrite(str(root / "crops" / f"defect_{k}.png"), np.full((20, 30, 3), 40 * k,
                                                                          np.uint8))  # fmt: skip
    return root


@pytest.fixture
def two(tmp_path: Path) -> tuple[Path, Path]:
    """The first inspection: four defects. The second: one 3 cm off (unchanged), one
    grown by half, one grown by 10 % only (unchanged), a new one, and one gone."""
    first = [_defect(1.0, 0.0, 0.20), _defect(2.0, 0.3, 0.10), _defect(3.0, -0.3, 0.30),
             _defect(4.0, 0.0, 0.12, "bar")]  # fmt: skip
    second = [_defect(2.0, 0.3, 0.15), _defect(1.03, 0.0, 0.20), _defect(3.0, -0.29, 0.33),
              _defect(5.0, 0.2, 0.08)]  # fmt: skip
    return _inspection(tmp_path / "a", first), _inspection(tmp_path / "b", second)


def test_defects_are_called_new_grown_unchanged_or_gone(two) -> None:
    a, b = (load_inspection(p) for p in two)
    changes = compare(a.defects, b.defects)
    status = {(None if c.before is None else c.before["id"],
               None if c.after is None else c.after["id"]): c.status for c in changes}  # fmt: skip
    assert status == {(None, 4): "new", (2, 1): "grown", (1, 2): "unchanged",
                      (3, 3): "unchanged", (4, None): "gone"}  # fmt: skip
    moved = {c.after["id"]: c.moved_m for c in changes if c.before and c.after}
    assert moved[2] == pytest.approx(0.03) and moved[3] == pytest.approx(0.01)
    grown = next(c for c in changes if c.status == "grown")
    assert grown.growth == pytest.approx(0.5)
    # 10 % up is not grown; at a 5 % bar it is (and 3 cm ≥ 1 cm)
    looser = compare(a.defects, b.defects, grow_ratio=0.05)
    assert sum(c.status == "grown" for c in looser) == 2
    # two defects farther apart than the radius are two defects
    tight = compare(a.defects, b.defects, radius=0.02)
    assert {c.status for c in tight if c.after and c.after["id"] == 2} == {"new"}


def test_the_command_writes_a_page_with_both_views_and_the_json(two, run) -> None:
    a, b = two
    result = run("report", "compare", a, b)
    assert result.code == 0, result.err
    assert "1 new, 1 grown, 2 unchanged, 1 gone, 0 not seen before, 0 not seen again" in result.out
    data = json.loads((b / "compare.json").read_text())
    assert data["counts"] == {"new": 1, "grown": 1, "unchanged": 2, "gone": 1,
                              "not seen before": 0, "not seen again": 0}  # fmt: skip
    assert data["changes"][0]["status"] == "new" and data["changes"][0]["before"]["id"] is None
    page = (b / "compare.html").read_text()
    assert page.count('alt="before"') == 4 and page.count('alt="after"') == 4
    assert "Re-inspection" in page and "grown" in page


def _coverage(root: Path, inspected_x: tuple[float, float]) -> None:
    """A wall at z = −1.2 sampled every 0.1 m, seen at 4 mm a pixel for x in
    ``inspected_x`` (a 10 cm defect on 25 px) and at 2 cm elsewhere (a 30 cm one on 15)."""
    xs, ys = np.meshgrid(np.arange(0.0, 6.0, 0.1), np.arange(-1.0, 1.0, 0.1))
    points = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, -1.2)])
    fine = (points[:, 0] >= inspected_x[0]) & (points[:, 0] <= inspected_x[1])
    footprint = np.where(fine, 0.004, 0.02)
    footprint[points[:, 1] > 0.9] = np.inf  # never seen
    np.savez(root / "coverage.npz", points=points, footprint=footprint, min_pixels=24.0)


def test_a_flight_that_did_not_look_cannot_call_a_defect_gone_or_new(two, run) -> None:
    """With coverage: the defect at x = 4 that the second flight never inspected is not
    seen again (not gone), the one at x = 5 that the first never inspected is not seen
    before (not new); where both flights inspected, the calls stay."""
    a, b = two
    _coverage(a, (0.0, 3.5))  # the first flight never looked beyond x = 3.5
    _coverage(b, (0.0, 3.5))  # nor did the second
    first, second = load_inspection(a), load_inspection(b)
    assert first.inspected([1.0, 0.0, -1.2], 0.1) and not first.inspected([4.0, 0.0, -1.2], 0.1)
    assert first.inspected([4.0, 0.0, -1.2], 0.6)  # a defect 0.6 m wide shows at 2 cm a pixel
    assert not first.inspected([1.0, 0.0, 0.5], 0.1)  # off the surface: nothing inspected
    changes = compare(first.defects, second.defects, inspected_before=first.inspected,
                      inspected_after=second.inspected)  # fmt: skip
    calls = sorted(c.status for c in changes)
    assert calls == ["grown", "not seen again", "not seen before", "unchanged", "unchanged"]
    _coverage(b, (0.0, 6.0))  # the second flight looked everywhere: gone is gone
    second = load_inspection(b)
    changes = compare(first.defects, second.defects, inspected_before=first.inspected,
                      inspected_after=second.inspected)  # fmt: skip
    assert sorted(c.status for c in changes if c.after is None) == ["gone"]
    assert sorted(c.status for c in changes if c.before is None) == ["not seen before"]
    result = run("report", "compare", a, b)
    assert result.code == 0 and "1 not seen before" in result.out, result.err
    (b / "coverage.npz").write_bytes(b"not a coverage map")
    result = run("report", "compare", a, b)
    assert result.code == 2 and "coverage.npz: not a coverage map" in result.err


def test_bad_inspections_are_one_line_and_leave_nothing(tmp_path: Path, run) -> None:
    a = _inspection(tmp_path / "a", [_defect(1.0, 0.0, 0.2)], crops=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    result = run("report", "compare", a, empty)
    assert result.code == 2 and "no defects.json" in result.err
    assert not (empty / "compare.html").exists()
    broken = _inspection(tmp_path / "c", [{"class": "nubby", "position": [1, 2]}])
    with pytest.raises(InputError, match=r"defect 1: position \[1, 2\] is not"):
        load_inspection(broken)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "defects.json").write_text("{")
    assert run("report", "compare", a, tmp_path / "d").code == 2
    # a defect without a view still compares (the page shows none)
    same = load_inspection(a)
    assert same.defects[0]["view"] is None
    assert [c.status for c in compare(same.defects, same.defects)] == ["unchanged"]


def test_the_vessel_inspected_again_has_grown_and_added_patches() -> None:
    base = patch_layout(VesselConfig())
    new = PatchSpec("nubby", 2.4, np.radians(-60), (0.1, 0.1))
    later = patch_layout(VesselConfig(grow=((2, 1.5), (6, 1.4)), add=(new,)))
    assert len(later) == len(base) + 1
    assert later[2].half == pytest.approx(tuple(1.5 * h for h in base[2].half))
    assert later[6].half == pytest.approx(tuple(1.4 * h for h in base[6].half))
    for i in set(range(len(base))) - {2, 6}:
        assert later[i].half == base[i].half and np.allclose(later[i].centre, base[i].centre)
    assert later[-1].kind == "nubby" and later[-1].centre[0] == pytest.approx(2.4)
    with pytest.raises(ValueError, match="no patch 40"):
        patch_layout(VesselConfig(grow=((40, 1.5),)))
