"""The post-flight inspection report of an onboard recording: the trajectory, the defects
(detections merged across frames, each with its class, 3-D position where stereo depth
placed it, and its best view) and the flight's statistics, as one self-contained HTML page
and a JSON file."""

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np

from aeroinspect.detect.localise import CONFIRM_FRAMES, Defect, Detection, merge
from aeroinspect.detect.predict import COLOURS
from aeroinspect.errors import InputError, read_text
from aeroinspect.onboard.recorder import SUMMARY, event_counts
from aeroinspect.report.flight import figure_png, html_report, series_figure
from aeroinspect.trajectory import Trajectory, read_tum


@dataclass
class Recording:
    root: Path
    summary: dict
    poses: Trajectory
    stats: list[dict]
    detections: list[dict]


def _number(value: str | None) -> float:
    if value in ("True", "False"):
        return float(value == "True")
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


NUMBER, COUNT, TEXT = (int, float), int, str
# what the report reads of a summary: key → the kinds its value may be (None: may be null)
SUMMARY_FIELDS = {
    "source": (TEXT,), "mode": (TEXT,), "frontend": (TEXT,), "seconds": NUMBER,
    "frames_in": (COUNT,), "processed": (COUNT,), "dropped": (COUNT,), "tracked": (COUNT,),
    "losses": (list,), "resets": (COUNT,), "poses_sent": (COUNT,),
    "detector_runs": (COUNT,), "detections": (COUNT,), "error": (TEXT, None),
    "interrupted": (bool,), "latency_ms": (dict,),
}  # fmt: skip
STATS_COLUMNS = ("timestamp", "ms_e2e", "ms_vo", "ms_wait", "features", "inliers")


def _kind_ok(value: object, kinds: tuple) -> bool:
    if value is None:
        return None in kinds
    if isinstance(value, bool) and bool not in kinds:
        return False
    return isinstance(value, tuple(k for k in kinds if k is not None))


def _checked_summary(summary: object, path: Path) -> dict:
    """The summary, or :class:`InputError` naming the field the report cannot read."""
    if not isinstance(summary, dict):
        raise InputError(f"{path}: not a summary (a JSON object)")
    for key, kinds in SUMMARY_FIELDS.items():
        if key not in summary or not _kind_ok(summary[key], kinds):
            raise InputError(f"{path}: field {key!r} missing or of the wrong kind")
    lat = summary["latency_ms"].get("end_to_end")
    if not isinstance(lat, dict) or not all(
        _kind_ok(lat.get(k), (*NUMBER, None)) for k in ("median", "p95")
    ):
        raise InputError(f"{path}: latency_ms.end_to_end needs a median and a p95")
    recording = summary.get("recording", {})
    if not isinstance(recording, dict) or (
        recording.get("complete", True) is False
        and not (_kind_ok(recording.get("frames"), (COUNT,)) and "error" in recording)
    ):
        raise InputError(f"{path}: field 'recording' is malformed")
    events = summary.get("events", [])
    if not isinstance(events, list) or not all(
        isinstance(e, dict) and isinstance(e.get("kind"), str) for e in events
    ):
        raise InputError(f"{path}: field 'events' is malformed")
    return summary


def _detection(line: str) -> dict:
    """One line of detections.jsonl, its fields checked (KeyError, TypeError, ValueError)."""
    record = json.loads(line)
    if not isinstance(record, dict):
        raise TypeError("not a JSON object")
    record["box"] = [float(v) for v in record["box"]]
    x1, y1, x2, y2 = record["box"]  # (ValueError if not 4)
    if not (np.all(np.isfinite(record["box"])) and x2 > x1 and y2 > y1):
        raise ValueError("box: x1 y1 x2 y2, finite, x2 > x1 and y2 > y1 expected")
    record["score"], record["frame"] = float(record["score"]), int(record["frame"])
    record["class"], record["timestamp"] = str(record["class"]), float(record["timestamp"])
    record["image"] = str(record["image"])
    if Path(record["image"]).is_absolute() or ".." in Path(record["image"]).parts:
        raise ValueError("image: a path inside the recording expected")
    if record.get("position") is not None:
        record["position"] = [float(v) for v in record["position"]]
        if len(record["position"]) != 3 or not np.all(np.isfinite(record["position"])):
            raise ValueError("position: 3 finite numbers expected")
        for key in ("width_m", "height_m"):
            value = record.get(key)
            record[key] = None if value is None else float(value)
        if record.get("covariance") is not None:
            cov = np.asarray(record["covariance"], float)  # (ValueError)
            if not (cov.shape == (3, 3) and np.all(np.isfinite(cov))
                    and np.allclose(cov, cov.T, rtol=1e-6, atol=1e-12)
                    and np.linalg.eigvalsh((cov + cov.T) / 2).min() >= 1e-10):  # fmt: skip
                raise ValueError("covariance: a symmetric positive-definite 3×3 expected")
            record["covariance"] = (cov + cov.T) / 2
    return record


def load_recording(root: Path) -> Recording:
    """Read what :class:`aeroinspect.onboard.recorder.Recorder` wrote; a folder without
    its summary is not a finished recording, and a file the report cannot read is an
    :class:`InputError` naming it."""
    if not (root / SUMMARY).is_file():
        raise InputError(f"{root}: not a finished onboard recording (no {SUMMARY})")
    try:
        summary = json.loads(read_text(root / SUMMARY))
    except json.JSONDecodeError as exc:
        raise InputError(f"{root / SUMMARY}: not JSON ({exc})") from None
    summary = _checked_summary(summary, root / SUMMARY)
    poses = read_tum(root / "poses.txt")
    stats = []
    if (root / "stats.csv").is_file():
        stats = list(csv.DictReader(read_text(root / "stats.csv").splitlines()))
        for number, row in enumerate(stats, start=2):
            if None in row or any(row.get(k) is None for k in STATS_COLUMNS):
                raise InputError(f"{root}/stats.csv:{number}: not the columns of a stats row")
    detections = []
    lines = read_text(root / "detections.jsonl").splitlines()
    for number, line in enumerate(lines, start=1):
        try:
            detections.append(_detection(line))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{root}/detections.jsonl:{number}: bad detection ({exc})") from None
    return Recording(root, summary, poses, stats, detections)


def _iou(a, b) -> float:
    x1, y1 = max(a[0], b[0]), max(a[1], b[1])
    x2, y2 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _by_image_overlap(records: list[dict], gap: float = 1.0, min_iou: float = 0.3) -> list[list]:
    """Detections without a 3-D position grouped in time order: one joins the group whose
    last box (same class, at most ``gap`` s earlier) it overlaps most."""
    groups: list[list[dict]] = []
    for r in sorted(records, key=lambda r: r["timestamp"]):
        best, best_iou = None, min_iou
        for g in groups:
            last = g[-1]
            if last["class"] != r["class"] or r["timestamp"] - last["timestamp"] > gap:
                continue
            overlap = _iou(last["box"], r["box"])
            if overlap >= best_iou:
                best, best_iou = g, overlap
        if best is None:
            groups.append([r])
        else:
            best.append(r)
    return groups


def defects_of(rec: Recording) -> list[dict]:
    """De-duplicated defects: localised detections fused (:func:`merge`), the others
    grouped by image overlap, each confirmed once seen in ``CONFIRM_FRAMES`` frames;
    confirmed first, then strongest first."""
    placed = [r for r in rec.detections if r.get("position") is not None]
    by_frame = {(r["frame"], tuple(r["box"])): r for r in placed}
    merged: list[Defect] = merge([
        Detection(r["frame"], r["timestamp"], r["class"], r["score"], tuple(r["box"]),
                  np.asarray(r["position"]), r.get("width_m"),
                  None if r.get("covariance") is None else np.asarray(r["covariance"]),
                  r.get("height_m"))
        for r in placed
    ])  # fmt: skip
    out = []
    for d in merged:
        best = by_frame[(d.best_frame, tuple(d.best_box))]
        out.append({
            "class": d.kind, "score": round(d.score, 3), "detections": d.detections,
            "position_m": [round(float(v), 3) for v in d.position],
            "width_m": round(d.width_m, 3), "time_s": best["timestamp"], "frame": d.best_frame,
            "box": best["box"], "image": best["image"], "confidence": round(d.confidence, 3),
            "frames": len(d.frames), "confirmed": d.confirmed,
        })  # fmt: skip
    for g in _by_image_overlap([r for r in rec.detections if r.get("position") is None]):
        best = max(g, key=lambda r: r["score"])
        frames = len({r["frame"] for r in g})
        out.append({
            "class": best["class"], "score": round(best["score"], 3), "detections": len(g),
            "position_m": None, "width_m": None, "time_s": best["timestamp"],
            "frame": best["frame"], "box": best["box"], "image": best["image"],
            "confidence": round(best["score"], 3), "frames": frames,
            "confirmed": frames >= CONFIRM_FRAMES,
        })  # fmt: skip
    return sorted(out, key=lambda d: (not d["confirmed"], -d["score"]))


def thumbnail(rec: Recording, defect: dict, size: int = 160) -> bytes:
    """The defect's best view: the box with a margin, outlined, as a PNG."""
    image = cv2.imread(str(rec.root / defect["image"]))
    if image is None:
        raise InputError(f"{rec.root / defect['image']}: missing or unreadable image")
    x1, y1, x2, y2 = defect["box"]
    mx, my = 0.5 * (x2 - x1) + 8, 0.5 * (y2 - y1) + 8
    h, w = image.shape[:2]
    a, b = int(max(0, x1 - mx)), int(max(0, y1 - my))
    c, d = int(min(w, x2 + mx)), int(min(h, y2 + my))
    colour = COLOURS[sum(map(ord, defect["class"])) % len(COLOURS)]
    cv2.rectangle(image, (int(x1), int(y1)), (int(x2), int(y2)), colour, 2)
    crop = image[b:d, a:c]
    if crop.size == 0:
        raise InputError(f"{rec.root / defect['image']}: the box {defect['box']} lies outside it")
    scale = size / max(crop.shape[:2])
    crop = cv2.resize(
        crop, (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale)))
    )
    ok, buf = cv2.imencode(".png", crop)
    return buf.tobytes() if ok else b""


def trajectory_figure(poses: Trajectory, defects: list[dict]) -> bytes:
    """Top view (x, z of the first camera frame) and side view (x, −y), with the placed
    defects by class."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    p = poses.positions
    kinds = sorted({d["class"] for d in defects})
    for ax, (i, j, sign, label) in zip(axes, ((0, 2, 1, "z forward [m]"), (0, 1, -1, "−y up [m]")),
                                         strict=True):  # fmt: skip
        if len(p):
            ax.plot(p[:, i], sign * p[:, j], "C0", lw=1.2, label="odometry")
            ax.scatter(p[0, i], sign * p[0, j], c="k", marker="o", s=25, label="start")
        for k, kind in enumerate(kinds):
            q = np.array([d["position_m"] for d in defects
                          if d["class"] == kind and d["position_m"] is not None])  # fmt: skip
            if len(q):
                ax.scatter(q[:, i], sign * q[:, j], marker="x", s=50, c=f"C{k + 1}", label=kind)
        ax.set_xlabel("x right [m]")
        ax.set_ylabel(label)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title("top view")
    axes[1].set_title("side view")
    fig.tight_layout()
    return figure_png(fig)


def _series(rec: Recording) -> bytes:
    if not rec.stats:
        return b""
    col = {k: np.array([_number(r.get(k, "")) for r in rec.stats]) for k in rec.stats[0]}
    t = col["timestamp"] - col["timestamp"][0]
    return series_figure(t, {
        "latency [ms]": {"end to end": col["ms_e2e"], "odometry": col["ms_vo"],
                         "queue wait": col["ms_wait"]},
        "tracking": {"features": col["features"], "inliers": col["inliers"]},
    })  # fmt: skip


def flight_statistics(summary: dict) -> dict[str, object]:
    lat = summary["latency_ms"]["end_to_end"]
    fmt = "–" if lat["median"] is None else f"{lat['median']:.1f} / {lat['p95']:.1f}"
    return {
        "source": summary["source"],
        "mode / front end": f"{summary['mode']} / {summary['frontend']}",
        "duration (s)": round(summary["seconds"], 1),
        "frames in / processed / dropped": (
            f"{summary['frames_in']} / {summary['processed']} / {summary['dropped']}"
        ),
        "tracked frames": summary["tracked"],
        "tracking losses (frames)": summary["losses"] or "none",
        "new maps after a loss": summary["resets"],
        "poses sent to the autopilot": summary["poses_sent"],
        "end-to-end latency median / p95 (ms)": fmt,
        "detector runs": summary["detector_runs"],
        "detections": summary["detections"],
        "run ended by": summary["error"] or ("signal" if summary["interrupted"] else "source end"),
        "recording": _completeness(summary.get("recording", {})),
        "events": event_counts(summary.get("events", [])),
    }


def _completeness(recording: dict) -> str:
    """Whether every frame of the run was recorded (recordings made before the field
    existed were only ever moved into place complete)."""
    if recording.get("complete", True):
        return "complete"
    return f"INCOMPLETE — {recording['frames']} frames, then: {recording['error']}"


def build_report(root: Path, html_path: Path, json_path: Path) -> dict[str, object]:
    """Write the HTML report and its JSON; returns the JSON payload."""
    rec = load_recording(root)
    defects = defects_of(rec)
    rows = [
        {"#": i + 1, "class": d["class"], "score": d["score"], "detections": d["detections"],
         "position (m)": d["position_m"] if d["position_m"] is not None else "no depth",
         "width (m)": d["width_m"] if d["width_m"] is not None else "–",
         "time (s)": round(d["time_s"] - (rec.poses.timestamps[0] if len(rec.poses) else 0), 2),
         "frames": d["frames"],
         "status": "confirmed" if d["confirmed"] else "candidate: look again",
         "thumbnail": thumbnail(rec, d)}
        for i, d in enumerate(defects)
    ]  # fmt: skip
    stats = flight_statistics(rec.summary)
    images = {"trajectory": trajectory_figure(rec.poses, defects), "flight": _series(rec)}
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(html_report(f"Inspection report: {root.name}", stats, images, rows))
    payload = {"recording": str(root), "statistics": rec.summary, "defects": defects}
    json_path.write_text(json.dumps(payload, indent=2) + "\n")
    return payload
