"""Re-inspection: the defects of two inspections of one asset, compared
(``aeroinspect report compare A B``).

Each inspection is a folder: a ``sim run`` output (``defects.json``, with the best view
of each defect in ``crops/``) or an onboard recording after ``aeroinspect report``
(``report.json``; the best views are cut from its frames). Both must give positions in
the same frame, the asset's (the simulator's vessel frame; a flight localised in the
first flight's saved map). Defects are paired by position, one to one (the assignment of
least total distance, scipy's ``linear_sum_assignment``), within ``radius``; a pair is
**grown** when its size (the longer side) went up by at least ``grow_ratio`` and
``grow_min`` metres, else **unchanged**; a defect of the later inspection without a pair
is **new**, one of the earlier **gone** — unless the other inspection never looked there
well enough: where an inspection wrote its coverage (``coverage.npz``, as ``sim run``
does), a defect without a pair at a place the later flight never saw finely enough to
show a defect of its size (its best footprint there ≤ size / the coverage's
``min_pixels``; :func:`aeroinspect.coverage.inspected_at`) is **not seen again**, and one
the earlier flight could not have shown is **not seen before** (a flight that did not
look cannot say a defect went or came).
Defects without a position (no depth) are left out and counted.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from aeroinspect.coverage import inspected_at, load_coverage
from aeroinspect.errors import InputError

STATUSES = ("new", "grown", "unchanged", "gone", "not seen before", "not seen again")


@dataclass
class Inspection:
    """One inspection's defects (dicts with ``class``, ``position`` (3,), ``size_m``,
    ``confidence``, ``view``: PNG bytes or None) and how many had no position."""

    root: Path
    defects: list[dict]
    unplaced: int
    coverage: tuple[np.ndarray, np.ndarray, float] | None = None  # load_coverage's
    _tree: cKDTree | None = field(default=None, repr=False, compare=False)

    def inspected(self, position, size: float) -> bool | None:
        """Whether this inspection saw the wall at ``position`` finely enough to show a
        defect of ``size`` m (None: no coverage written)."""
        if self.coverage is None:
            return None
        points, footprint, min_pixels = self.coverage
        if self._tree is None:  # one search tree for all of a comparison's questions
            self._tree = cKDTree(points)
        at = np.asarray(position, float)[None]
        return bool(inspected_at(self._tree, footprint, min_pixels, at, np.array([size]))[0])


@dataclass
class Change:
    status: str
    before: dict | None
    after: dict | None
    moved_m: float | None = None  # position difference of a pair
    growth: float | None = None  # size after / before − 1


def _number(value, where: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {value!r} is not a number") from None
    if not np.isfinite(out):
        raise InputError(f"{where}: {value!r} is not a finite number")
    return out


def _view(path: Path) -> bytes | None:
    if not path.is_file():
        return None
    image = cv2.imread(str(path))
    if image is None:
        raise InputError(f"{path}: not a readable image")
    ok, png = cv2.imencode(".png", image)
    return png.tobytes() if ok else None


def load_inspection(root: Path) -> Inspection:
    """The defects of a ``sim run`` output or a reported onboard recording; one line
    naming the file when it is neither or is malformed."""
    if not root.is_dir():
        raise InputError(f"{root}: no such folder")
    sim, onboard = root / "defects.json", root / "report.json"
    path = sim if sim.is_file() else onboard
    if not path.is_file():
        raise InputError(
            f"{root}: no defects.json (sim run) or report.json (run `aeroinspect report` on"
            " a recording first)"
        )
    try:
        rows = json.loads(path.read_text(encoding="utf-8"))["defects"]
        if not isinstance(rows, list):
            raise TypeError("defects is not a list")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a defect list ({exc})") from None
    recording = None
    if path == onboard:  # the views are cut from the recording's frames
        from aeroinspect.report.recording import load_recording, thumbnail

        recording = load_recording(root)
    defects, unplaced = [], 0
    for k, row in enumerate(rows, 1):
        where = f"{path}: defect {k}"
        if not isinstance(row, dict) or "class" not in row:
            raise InputError(f"{where}: not a defect (no class)")
        position = row.get("position", row.get("position_m"))
        if position is None:
            unplaced += 1
            continue
        if not isinstance(position, list) or len(position) != 3:
            raise InputError(f"{where}: position {position!r} is not [x, y, z]")
        xyz = np.array([_number(v, where) for v in position])
        sides = [row.get("width_m"), row.get("height_m")]
        sides = [_number(v, where) for v in sides if v is not None]
        if not sides:
            raise InputError(f"{where}: no size (width_m)")
        if recording is None:
            view = _view(root / "crops" / f"defect_{k}.png")
        else:
            view = thumbnail(recording, row)
        defects.append({
            "id": k, "class": str(row["class"]), "position": xyz, "size_m": max(sides),
            "confidence": row.get("confidence"), "view": view,
        })  # fmt: skip
    coverage = None
    if (root / "coverage.npz").is_file():
        try:
            coverage = load_coverage(root / "coverage.npz")
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise InputError(f"{root / 'coverage.npz'}: not a coverage map ({exc})") from None
    return Inspection(root, defects, unplaced, coverage)


def compare(
    before: list[dict],
    after: list[dict],
    radius: float = 0.15,
    grow_ratio: float = 0.2,
    grow_min: float = 0.01,
    inspected_before=None,
    inspected_after=None,
) -> list[Change]:
    """The changes from ``before`` to ``after`` (see the module's docstring), in the order
    of ``STATUSES``. ``inspected_before`` / ``inspected_after``: whether that inspection
    inspected a position (callables giving True, False or None for unknown), for the
    defects without a pair."""
    changes: list[Change] = []
    paired_a, paired_b = set(), set()
    if before and after:
        a = np.array([d["position"] for d in before])
        b = np.array([d["position"] for d in after])
        dist = np.linalg.norm(a[:, None] - b[None], axis=2)
        rows, cols = linear_sum_assignment(np.where(dist <= radius, dist, 1e6))
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            if dist[i, j] > radius:
                continue
            paired_a.add(i)
            paired_b.add(j)
            s0, s1 = before[i]["size_m"], after[j]["size_m"]
            growth = s1 / s0 - 1 if s0 > 0 else float("inf")
            grown = s1 - s0 >= grow_min and growth >= grow_ratio
            status = "grown" if grown else "unchanged"
            changes.append(Change(status, before[i], after[j], float(dist[i, j]), growth))

    def unseen(inspected, d: dict) -> bool:
        return inspected is not None and inspected(d["position"], d["size_m"]) is False

    changes += [Change("not seen before" if unseen(inspected_before, d) else "new", None, d)
                for j, d in enumerate(after) if j not in paired_b]  # fmt: skip
    changes += [Change("not seen again" if unseen(inspected_after, d) else "gone", d, None)
                for i, d in enumerate(before) if i not in paired_a]  # fmt: skip
    return sorted(changes, key=lambda c: STATUSES.index(c.status))


def _side(d: dict | None) -> dict:
    if d is None:
        return {"id": None, "class": None, "size_m": None, "position_m": None}
    return {"id": d["id"], "class": d["class"], "size_m": round(d["size_m"], 3),
            "position_m": [round(float(v), 3) for v in d["position"]]}  # fmt: skip


def payload(a: Inspection, b: Inspection, changes: list[Change], radius: float) -> dict:
    """The comparison as JSON."""
    return {
        "before": str(a.root), "after": str(b.root), "radius_m": radius,
        "counts": {s: sum(c.status == s for c in changes) for s in STATUSES},
        "unplaced": {"before": a.unplaced, "after": b.unplaced},
        "changes": [
            {"status": c.status, "before": _side(c.before), "after": _side(c.after),
             "moved_m": None if c.moved_m is None else round(c.moved_m, 4),
             "growth": None if c.growth is None else round(c.growth, 3)}
            for c in changes
        ],
    }  # fmt: skip


def html_page(a: Inspection, b: Inspection, changes: list[Change], radius: float) -> str:
    """A self-contained page: counts, then one row per change with both views."""
    from aeroinspect.report.flight import html_report

    counts = {f"{s}_defects": sum(c.status == s for c in changes) for s in STATUSES}
    summary = {"before": str(a.root), "after": str(b.root), "pairing_radius_m": radius,
               **counts, "defects_without_position": f"{a.unplaced} / {b.unplaced}"}  # fmt: skip
    rows = []
    for c in changes:
        one = c.after or c.before
        rows.append({
            "status": c.status, "class": one["class"],
            "before_size_cm": None if c.before is None else round(100 * c.before["size_m"], 1),
            "after_size_cm": None if c.after is None else round(100 * c.after["size_m"], 1),
            "moved_cm": None if c.moved_m is None else round(100 * c.moved_m, 1),
            "position_m": ", ".join(f"{v:.2f}" for v in one["position"]),
            "before": None if c.before is None else c.before["view"],
            "after": None if c.after is None else c.after["view"],
        })  # fmt: skip
    return html_report(f"Re-inspection: {a.root.name} → {b.root.name}", summary, {}, rows,
                       heading="Changes")  # fmt: skip
