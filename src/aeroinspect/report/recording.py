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

from aeroinspect.detect.localise import Defect, Detection, merge
from aeroinspect.detect.predict import COLOURS
from aeroinspect.errors import InputError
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


def _number(value: str) -> float:
    if value in ("True", "False"):
        return float(value == "True")
    try:
        return float(value)
    except ValueError:
        return float("nan")


def load_recording(root: Path) -> Recording:
    """Read what :class:`aeroinspect.onboard.recorder.Recorder` wrote; a folder without
    its summary is not a finished recording."""
    if not (root / SUMMARY).is_file():
        raise InputError(f"{root}: not a finished onboard recording (no {SUMMARY})")
    try:
        summary = json.loads((root / SUMMARY).read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{root / SUMMARY}: not JSON ({exc})") from None
    poses = read_tum(root / "poses.txt")
    stats = []
    if (root / "stats.csv").is_file():
        with (root / "stats.csv").open() as handle:
            stats = list(csv.DictReader(handle))
    detections = []
    lines = (root / "detections.jsonl").read_text().splitlines()
    for number, line in enumerate(lines, start=1):
        try:
            record = json.loads(line)
            record["box"] = [float(v) for v in record["box"]]
            record["score"], record["frame"] = float(record["score"]), int(record["frame"])
            record["class"], record["timestamp"] = str(record["class"]), float(record["timestamp"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{root}/detections.jsonl:{number}: bad detection ({exc})") from None
        detections.append(record)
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


def defects_of(rec: Recording, radius: float = 0.3) -> list[dict]:
    """De-duplicated defects: localised detections merged within ``radius`` metres
    (:func:`merge`), the others grouped by image overlap; strongest first."""
    placed = [r for r in rec.detections if r.get("position") is not None]
    by_frame = {(r["frame"], tuple(r["box"])): r for r in placed}
    merged: list[Defect] = merge([
        Detection(r["frame"], r["timestamp"], r["class"], r["score"], tuple(r["box"]),
                  np.asarray(r["position"]), r.get("width_m"))
        for r in placed
    ])  # fmt: skip
    out = []
    for d in merged:
        best = by_frame[(d.best_frame, tuple(d.best_box))]
        out.append({
            "class": d.kind, "score": round(d.score, 3), "detections": d.detections,
            "position_m": [round(float(v), 3) for v in d.position],
            "width_m": round(d.width_m, 3), "time_s": best["timestamp"], "frame": d.best_frame,
            "box": best["box"], "image": best["image"],
        })  # fmt: skip
    for g in _by_image_overlap([r for r in rec.detections if r.get("position") is None]):
        best = max(g, key=lambda r: r["score"])
        out.append({
            "class": best["class"], "score": round(best["score"], 3), "detections": len(g),
            "position_m": None, "width_m": None, "time_s": best["timestamp"],
            "frame": best["frame"], "box": best["box"], "image": best["image"],
        })  # fmt: skip
    return sorted(out, key=lambda d: -d["score"])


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
