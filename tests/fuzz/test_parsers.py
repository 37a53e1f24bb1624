"""Every text parser, fed mutations of a valid file (bytes flipped, cut, inserted, lines
dropped or repeated, random text): it gives a valid result or an InputError / ConfigError
that names the file — never another exception (the budget: mutations.py)."""

import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from aeroinspect.camera import CAM_YAML_SCHEMA
from aeroinspect.errors import ConfigError, InputError

sys.path.insert(0, str(Path(__file__).parent))
from mutations import FUZZ, holds, mutated

# -- the valid files the mutations start from ------------------------------------------

TUM = b"""# timestamp tx ty tz qx qy qz qw
1.0 0.0 0.0 0.0 0.0 0.0 0.0 1.0
1.1 0.1 0.0 0.0 0.0 0.0 0.0 1.0
1.2 0.2 0.01 0.0 0.0 0.0 0.0871557 0.9961947
"""
EUROC_CSV = b"""#timestamp, p_x [m], p_y [m], p_z [m], q_w [], q_x [], q_y [], q_z []
1403715273262142976,0.878,2.142,0.947,0.060,-0.828,-0.058,-0.553
1403715273267142912,0.878,2.142,0.947,0.060,-0.828,-0.058,-0.553,0.1,0.2
1403715273272142848,0.879,2.143,0.948,0.061,-0.827,-0.059,-0.554
"""
KITTI_POSES = b"""1 0 0 0 0 1 0 0 0 0 1 0
0.9999 0.0001 0.01 0.05 -0.0001 1 0.0002 -0.01 -0.01 -0.0002 0.9999 0.8
0.9998 0.0002 0.02 0.10 -0.0002 1 0.0003 -0.02 -0.02 -0.0003 0.9998 1.6
"""
KITTI_CALIB = b"""P0: 7.18856e+02 0 6.071928e+02 0 0 7.18856e+02 1.852157e+02 0 0 0 1 0
P1: 7.18856e+02 0 6.071928e+02 -3.861448e+02 0 7.18856e+02 1.852157e+02 0 0 0 1 0
Tr: 4.3e-04 -1 -8.1e-03 -1.2e-02 -7.2e-03 8.1e-03 -1 -5.4e-02 1 4.9e-04 -7.2e-03 -2.9e-01
"""
CAM_YAML = CAM_YAML_SCHEMA.encode()
OPENCV_YAML = b"""%YAML:1.0
---
Camera.fx: 458.654
Camera.fy: 457.296
Camera.cx: 367.215
Camera.cy: 248.375
Camera.k1: -0.28340811
Camera.k2: 0.07395907
Camera.p1: 0.00019359
Camera.p2: 1.76187114e-05
Camera.width: 752
Camera.height: 480
Camera.fps: 20.0
Camera.bf: 47.90639384423901
"""
SENSOR_YAML = b"""sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375]
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""
YOLO_TXT = b"""0 0.5 0.5 0.2 0.3
1 0.25 0.75 0.1 0.1

0 0.9 0.1 0.05 0.08
"""
VOC_XML = b"""<annotation>
  <filename>a.jpg</filename>
  <size><width>200</width><height>200</height><depth>3</depth></size>
  <object><name>crazing</name>
    <bndbox><xmin>10</xmin><ymin>20</ymin><xmax>120</xmax><ymax>180</ymax></bndbox>
  </object>
  <object><name>patches</name>
    <bndbox><xmin>1</xmin><ymin>2</ymin><xmax>30</xmax><ymax>40</ymax></bndbox>
  </object>
</annotation>
"""
DATASET_YAML = b"""path: .
train: images/train
val: images/val
names:
  0: rust
  1: crazing
"""
SETTINGS_YAML = b"""alpha: 0.5
tau: 0.3
beta_con: 0.3
alpha_sha: 1.0
sigma: 1.0
"""


# -- the targets ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "valid", "reader"),
    [
        ("traj.txt", TUM, "tum"),
        ("data.csv", EUROC_CSV, "euroc"),
        ("poses.txt", KITTI_POSES, "kitti"),
    ],
)
@FUZZ
@given(data=st.data())
def test_trajectories(tmp_path: Path, name: str, valid: bytes, reader: str, data) -> None:
    from aeroinspect.trajectory import read_euroc_csv, read_kitti, read_tum

    parse = {"tum": read_tum, "euroc": read_euroc_csv, "kitti": read_kitti}[reader]
    holds(parse, tmp_path / name, data.draw(mutated(valid)))


@FUZZ
@given(data=mutated(KITTI_CALIB))
def test_kitti_calibration(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.datasets.kitti import read_calib

    holds(read_calib, tmp_path / "calib.txt", data)


@pytest.mark.parametrize(("name", "valid"), [("cam.yaml", CAM_YAML), ("orb.yaml", OPENCV_YAML)])
@FUZZ
@given(data=st.data())
def test_camera_files(tmp_path: Path, name: str, valid: bytes, data) -> None:
    from aeroinspect.datasets.detect import load_rig

    holds(load_rig, tmp_path / name, data.draw(mutated(valid)))


@FUZZ
@given(data=mutated(SENSOR_YAML))
def test_euroc_sensor_yaml(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.datasets.euroc import read_sensor

    holds(read_sensor, tmp_path / "sensor.yaml", data)


@FUZZ
@given(data=mutated(YOLO_TXT))
def test_yolo_labels(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.detect.data import read_yolo

    holds(lambda p: read_yolo(p, 2, (320, 240)), tmp_path / "a.txt", data)


@FUZZ
@given(data=mutated(VOC_XML))
def test_voc_annotations(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.detect.data import read_voc

    names = ("crazing", "patches")
    holds(lambda p: read_voc(p, names, (200, 200)), tmp_path / "a.xml", data)


@FUZZ
@given(data=mutated(DATASET_YAML))
def test_dataset_yaml(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.detect.data import load_dataset

    for split in ("train", "val"):
        for folder, name in (("images", "a.png"), ("labels", "a.txt")):
            (tmp_path / folder / split).mkdir(parents=True, exist_ok=True)
            (tmp_path / folder / split / name).write_bytes(b"")  # found, never read
    holds(load_dataset, tmp_path / "data.yaml", data)


@FUZZ
@given(data=mutated(SETTINGS_YAML))
def test_settings_yaml(tmp_path: Path, data: bytes) -> None:
    from aeroinspect.config import build_config, load_yaml
    from aeroinspect.enhance.afe import AFEConfig

    holds(lambda p: build_config(AFEConfig, load_yaml(p), where=str(p)), tmp_path / "a.yaml", data)


@pytest.fixture(scope="module")
def recording_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """A finished onboard recording (3 stereo frames, 2 detections), file by file."""
    import numpy as np

    from aeroinspect.camera import CameraRig, PinholeCamera
    from aeroinspect.datasets.base import Frame
    from aeroinspect.onboard.recorder import Recorder
    from aeroinspect.trajectory import Trajectory

    cam = PinholeCamera(100.0, 100.0, 40.0, 30.0, (80, 60))
    T = np.eye(4)
    T[0, 3] = -0.1
    root = tmp_path_factory.mktemp("rec") / "flight"
    rec = Recorder(root, CameraRig(cam, 5.0, cam, T))
    image = np.random.default_rng(0).integers(0, 255, (60, 80), dtype=np.uint8)
    for i in range(3):
        rec.add_frame(Frame(i, 10.0 + i, image, image))
    for i, position in enumerate(([0.0, 0.0, 2.0], None)):
        rec.add_detections(i, image, [{"frame": i, "timestamp": 10.0 + i, "class": "bar",
                                       "score": 0.8, "box": [10.0, 10.0, 30.0, 25.0],
                                       "pose": np.eye(4).tolist(), "position": position,
                                       "width_m": 0.1}])  # fmt: skip
    summary = {"source": "test", "mode": "stereo", "frontend": "orb", "seconds": 3.0,
               "frames_in": 3, "processed": 3, "dropped": 0, "tracked": 3, "losses": [],
               "resets": 0, "poses_sent": 0, "detector_runs": 2, "detections": 2,
               "error": None, "interrupted": False, "events": [],
               "latency_ms": {"end_to_end": {"median": 20.0, "p95": 30.0}}}  # fmt: skip
    stats = [{"frame": i, "timestamp": 10.0 + i, "state": "tracking", "features": 500,
              "inliers": 200, "sent": False, "ms_wait": 1.0, "ms_vo": 18.0, "ms_e2e": 20.0}
             for i in range(3)]  # fmt: skip
    poses = Trajectory.from_matrices(10.0 + np.arange(3.0), np.stack([np.eye(4)] * 3))
    rec.close(poses, stats, summary)
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@FUZZ
@given(data=st.data())
def test_recordings(tmp_path: Path, recording_files: dict[str, bytes], data) -> None:
    """One of a recording's text files mutated, then read as the report reads it (the
    summary's table, the defects and their thumbnails; the plots take what these give):
    a result, or one error naming a file of the recording."""
    from aeroinspect.report.recording import (
        defects_of,
        flight_statistics,
        load_recording,
        thumbnail,
    )

    root = tmp_path / "flight"
    target = data.draw(st.sampled_from(["onboard.json", "detections.jsonl", "stats.csv",
                                        "poses.txt"]))  # fmt: skip
    for name, content in recording_files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data.draw(mutated(content)) if name == target else content)
    try:
        rec = load_recording(root)
        flight_statistics(rec.summary)
        for defect in defects_of(rec):
            thumbnail(rec, defect)
    except (InputError, ConfigError) as exc:
        assert "flight" in str(exc), f"the error does not name the recording: {exc}"


@pytest.fixture(scope="module")
def listening_link():
    """A MAVLink link listening on a loopback port, and a socket that writes to it."""
    import socket

    from aeroinspect.link import MavlinkLink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    link = MavlinkLink(f"udpin:127.0.0.1:{port}")
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield link, peer, ("127.0.0.1", port)
    peer.close()
    link.close()


def _heartbeat() -> bytes:
    from aeroinspect.link.mavlink import mavutil

    encoder = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return encoder.heartbeat_encode(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                    mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0,
                                    mavutil.mavlink.MAV_STATE_ACTIVE).pack(encoder)  # fmt: skip


@FUZZ
@given(data=mutated(_heartbeat()))
def test_incoming_mavlink(listening_link, data: bytes) -> None:
    """Datagrams from the autopilot's side, mutated heartbeats or noise: the link's
    receiving thread lives on (what does not decode is counted, not raised)."""
    link, peer, address = listening_link
    if data:
        peer.sendto(data, address)
    assert link._thread.is_alive()


def test_the_link_still_hears_a_valid_heartbeat_after_the_fuzzing(listening_link) -> None:
    import time

    link, peer, address = listening_link
    heard = link.peer.heartbeats
    end = time.monotonic() + 10
    while link.peer.heartbeats == heard and time.monotonic() < end:
        peer.sendto(_heartbeat(), address)
        time.sleep(0.05)
    assert link.peer.heartbeats > heard and link._thread.is_alive()
