"""The post-flight report of an onboard recording: defects merged in 3-D, best views,
self-contained HTML; and a flight over a wall with corrosion, detector in the loop."""

import json
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.euroc import write_euroc
from aeroinspect.detect.synth import synth_image
from aeroinspect.onboard.recorder import Recorder
from aeroinspect.trajectory import Trajectory

CAM = PinholeCamera(400.0, 400.0, 200.0, 150.0, (400, 300))


def stereo_rig() -> CameraRig:
    T = np.eye(4)
    T[0, 3] = -0.1
    return CameraRig(CAM, 5.0, CAM, T)


def detection(frame: int, kind: str, score: float, position) -> dict:
    return {"frame": frame, "timestamp": 10.0 + frame, "class": kind, "score": score,
            "box": [100.0, 100.0, 140.0, 130.0], "pose": np.eye(4).tolist(),
            "position": position, "width_m": 0.1}  # fmt: skip


def recording(root: Path) -> Path:
    rng = np.random.default_rng(0)
    rec = Recorder(root, stereo_rig())
    image = rng.integers(0, 255, (300, 400), dtype=np.uint8)
    for i in range(3):
        rec.add_frame(Frame(i, 10.0 + i, image, image))
    rec.add_detections(0, image, [detection(0, "bar", 0.9, [0.0, 0.0, 2.0])])
    rec.add_detections(1, image, [detection(1, "bar", 0.6, [0.05, 0.0, 2.0]),
                                  detection(1, "nubby", 0.5, [1.0, 0.0, 2.0])])  # fmt: skip
    rec.add_detections(2, image, [detection(2, "fastener", 0.4, None)])
    poses = Trajectory.from_matrices(np.array([10.0, 11.0, 12.0]), np.stack([np.eye(4)] * 3))
    summary = {"source": "test", "mode": "stereo", "frontend": "orb", "seconds": 3.0,
               "frames_in": 3, "processed": 3, "dropped": 0, "tracked": 3, "losses": [],
               "resets": 0, "poses_sent": 0, "detector_runs": 3, "detections": 4,
               "error": None, "interrupted": False,
               "latency_ms": {"end_to_end": {"median": 20.0, "p95": 30.0}}}  # fmt: skip
    rec.close(poses, [], summary)
    return root


def test_report_merges_nearby_detections_and_embeds_everything(run, tmp_path: Path) -> None:
    root = recording(tmp_path / "flight")
    result = run("report", root)
    assert result.code == 0, result.err
    payload = json.loads((root / "report.json").read_text())
    defects = payload["defects"]
    assert [d["class"] for d in defects] == ["bar", "nubby", "fastener"]
    assert defects[0]["detections"] == 2 and defects[0]["frame"] == 0  # the best view
    assert np.allclose(defects[0]["position_m"], [0.025, 0.0, 2.0])
    assert defects[2]["position_m"] is None  # no depth: grouped in the image only
    page = (root / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 4  # 3 thumbnails + the trajectory
    assert "http://" not in page and "https://" not in page and "<script" not in page


def test_report_refuses_unfinished_or_broken_recordings(run, tmp_path: Path) -> None:
    (tmp_path / "half").mkdir()
    r = run("report", tmp_path / "half")
    assert r.code == 2 and "not a finished onboard recording" in r.err
    root = recording(tmp_path / "flight")
    with (root / "detections.jsonl").open("a") as handle:
        handle.write('{"frame": 3, "class": "bar"}\n')
    r = run("report", root)
    assert r.code == 2 and "detections.jsonl:5: bad detection" in r.err
    assert not (root / "report.html").exists() and not (root / "report.json").exists()


def test_recorder_refuses_a_used_folder(tmp_path: Path) -> None:
    from aeroinspect.errors import InputError

    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        Recorder(tmp_path / "used", stereo_rig())


def corroded_wall(seed: int = 4) -> np.ndarray:
    """A textured wall (BGR) with one synthetic corrosion patch pasted in its middle."""
    import cv2

    from aeroinspect.datasets.synthetic import inspection_scene

    img, boxes = synth_image(np.random.default_rng(seed), 320, 3)
    _, x1, y1, x2, y2 = (int(v) for v in boxes[0])
    patch = img[max(0, y1 - 10) : y2 + 10, max(0, x1 - 10) : x2 + 10]
    wall = cv2.cvtColor(inspection_scene(300, 460, seed=5), cv2.COLOR_GRAY2BGR)
    h, w = patch.shape[:2]
    wall[150 - h // 2 : 150 - h // 2 + h, 230 - w // 2 : 230 - w // 2 + w] = patch
    return wall


@pytest.mark.slow
def test_flight_along_a_corroded_wall_places_the_detections_on_it(run, tmp_path: Path) -> None:
    """A stereo camera slides along a wall 3.33 m away (12 px disparity) with a corrosion
    patch; the shipped synthetic-data AMCD runs in the loop; every detection carries the
    odometry's pose and the report places the defects on the wall."""
    from aeroinspect.detect.deploy import export_onnx
    from aeroinspect.detect.train import load_model

    weights = Path(__file__).parents[2] / "src/aeroinspect/detect/weights/amcd_synth.pt"
    onnx = tmp_path / "amcd.onnx"
    export_onnx(load_model(weights), onnx)
    wall = corroded_wall()
    frames = [Frame(i, 10.0 + i / 5, wall[:, 28 + i : 428 + i].copy(),
                    wall[:, 40 + i : 440 + i].copy()) for i in range(10)]  # fmt: skip
    write_euroc(tmp_path / "seq", frames, stereo_rig())
    rec = tmp_path / "flight"
    result = run("onboard", "--replay", tmp_path / "seq", "--frontend", "orb", "--detect", onnx,
                 "--detect-rate", "5", "--record", rec)  # fmt: skip
    assert result.code == 0, result.err
    lines = [json.loads(ln) for ln in (rec / "detections.jsonl").read_text().splitlines()]
    assert lines and all(ln["pose"] is not None for ln in lines)
    assert all((rec / ln["image"]).is_file() for ln in lines)
    assert run("report", rec).code == 0
    defects = json.loads((rec / "report.json").read_text())["defects"]
    placed = [d for d in defects if d["position_m"] is not None]
    assert placed and len(defects) < len(lines)  # merged across frames
    assert all(abs(d["position_m"][2] - 400 * 0.1 / 12) < 0.2 for d in placed), placed
