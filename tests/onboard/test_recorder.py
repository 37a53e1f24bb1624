"""The flight recorder under a fault: the disk fills during the recording."""

import errno
import json
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.onboard.recorder import Recorder
from aeroinspect.trajectory import Trajectory

CAM = PinholeCamera(200.0, 200.0, 80.0, 60.0, (160, 120))
SUMMARY = {"source": "test", "mode": "mono", "frontend": "orb", "seconds": 5.0,
           "frames_in": 5, "processed": 5, "dropped": 0, "tracked": 5, "losses": [],
           "resets": 0, "poses_sent": 0, "detector_runs": 0, "detections": 0,
           "error": None, "interrupted": False,
           "latency_ms": {"end_to_end": {"median": 20.0, "p95": 30.0}}}  # fmt: skip


def test_a_disk_that_fills_leaves_a_readable_recording_reported_incomplete(
    run, tmp_path: Path
) -> None:
    """The frame writer gets ENOSPC on the third frame: the run's frames after it are not
    recorded, close() still finishes what was written, moves it into place, marks it
    incomplete with the reason, and says so in its error; the report shows it."""
    root = tmp_path / "flight"
    rec = Recorder(root, CameraRig(CAM, 5.0))
    add, calls = rec.euroc.add, []

    def fills_up(frame: Frame) -> None:
        calls.append(frame.index)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        add(frame)

    rec.euroc.add = fills_up
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (120, 160), dtype=np.uint8) for _ in range(5)]
    for i, image in enumerate(images):
        rec.add_frame(Frame(i, 10.0 + i, image))
    poses = Trajectory.from_matrices(10.0 + np.arange(5.0), np.stack([np.eye(4)] * 5))
    with pytest.raises(InputError, match=r"No space left on device.*incomplete: the 2 frames"):
        rec.close(poses, [], SUMMARY)
    assert not list(tmp_path.glob(".flight.partial-*"))  # moved into place, not left behind
    summary = json.loads((root / "onboard.json").read_text())
    assert summary["recording"]["complete"] is False and summary["recording"]["frames"] == 2
    assert "No space left on device" in summary["recording"]["error"]
    recorded = open_dataset(root)
    assert len(recorded) == 2
    for i in range(2):
        np.testing.assert_array_equal(recorded.frame(i).image, images[i])
    assert len(open_dataset(root).timestamps) == 2
    result = run("report", root)
    assert result.code == 0, result.err
    page = (root / "report.html").read_text()
    assert "INCOMPLETE — 2 frames, then: recording" in page


def test_a_complete_recording_says_so(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "flight", CameraRig(CAM, 5.0))
    image = np.zeros((120, 160), np.uint8)
    for i in range(3):
        rec.add_frame(Frame(i, 10.0 + i, image))
    poses = Trajectory.from_matrices(10.0 + np.arange(3.0), np.stack([np.eye(4)] * 3))
    root = rec.close(poses, [], SUMMARY)
    recording = json.loads((root / "onboard.json").read_text())["recording"]
    assert recording["complete"] is True and recording["error"] is None
    assert recording["frames"] == 3 == len(open_dataset(root))
