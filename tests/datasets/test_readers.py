"""Dataset readers on the real snippets, the EuRoC round trip, and bad datasets."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.camera import CameraRig, PinholeCamera, rig_from_mapping, rig_to_mapping
from aeroinspect.config import load_yaml
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.detect import detect_format, open_dataset
from aeroinspect.datasets.euroc import EurocSequence, write_euroc
from aeroinspect.datasets.kitti import read_calib
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.trajectory import Trajectory


def test_euroc_stereo_with_external_gt(shared_data: Path) -> None:
    root = shared_data / "euroc_v101_micro"
    seq = open_dataset(root, gt=root / "groundtruth/V1_01_easy_vicon2gt_asl.csv")
    assert detect_format(root) == "euroc" and isinstance(seq, EurocSequence)
    info = seq.info()
    assert info["frames"] == 50 and info["stereo"] and info["resolution"] == [752, 480]
    assert info["rate_hz"] == pytest.approx(20.0, rel=1e-3)
    assert info["groundtruth"]["frames_covered"] == 50
    frame = seq.frame(3)
    assert frame.right is not None and frame.image.shape == (480, 752)
    assert frame.timestamp == pytest.approx(1403715273.412143, abs=1e-6)
    mono = open_dataset(root, mono=True)
    assert not mono.rig.stereo and mono.frame(0).right is None and mono.groundtruth is None


def test_tum_with_its_distortion(shared_data: Path) -> None:
    seq = open_dataset(shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f")
    info = seq.info()
    assert info["format"] == "tum" and info["frames"] == 20 and info["channels"] == 3
    assert info["camera"]["fx"] == pytest.approx(520.908620)
    assert len(info["camera"]["distortion"]) == 5 and info["camera"]["distortion"][4] == 0.917205
    assert (
        info["groundtruth"]["repeated_stamps"] == 1 and info["groundtruth"]["frames_covered"] == 20
    )
    assert any("camera from" in n for n in info["notes"])


def test_kitti_calib_without_keys_and_assumed_times(shared_data: Path) -> None:
    path = shared_data / "kitti_odom_snippets/KITTI_sequence_1"
    calib = read_calib(path / "calib.txt")
    assert calib["P1"][0, 3] == pytest.approx(-379.8145)
    info = open_dataset(path).info()
    assert info["format"] == "kitti" and info["frames"] == 51
    assert info["timestamps"] == "assumed from 10 Hz" and info["duration_s"] == pytest.approx(5.0)
    # image_r joined the shared data with issue 20: the snippet is real stereo now
    assert info["camera"]["fx"] == pytest.approx(707.0912) and info["stereo"]
    assert open_dataset(path, fps=20).info()["duration_s"] == pytest.approx(2.5)


def test_kitti_with_keys_stereo_and_times(tmp_path: Path) -> None:
    image = inspection_scene(60, 80)
    for side in ("image_0", "image_1"):
        for i in range(3):
            (tmp_path / side).mkdir(exist_ok=True)
            cv2.imwrite(str(tmp_path / side / f"{i:06d}.png"), image)
    (tmp_path / "calib.txt").write_text(
        "P0: 700 0 40 0 0 700 30 0 0 0 1 0\nP1: 700 0 40 -350 0 700 30 0 0 0 1 0\n"
        "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n"
    )
    (tmp_path / "times.txt").write_text("0.0\n0.1\n0.25\n")
    seq = open_dataset(tmp_path)
    assert seq.rig.stereo and seq.info()["baseline_m"] == pytest.approx(0.5)
    assert seq.timestamps.tolist() == [0.0, 0.1, 0.25] and seq.assumed_rate is None
    assert seq.frame(2).right is not None


def test_euroc_round_trip_is_exact(tmp_path: Path) -> None:
    left = PinholeCamera(458.654, 457.296, 367.215, 248.375, (80, 60), (-0.28, 0.07, 1e-4, 2e-5))
    T = np.eye(4)
    T[0, 3] = -0.11
    rig = CameraRig(left, 20.0, left, T)
    rng = np.random.default_rng(0)
    frames = [
        Frame(
            i,
            1403715273.262143 + 0.05 * i,
            rng.integers(0, 256, (60, 80), np.uint8),
            rng.integers(0, 256, (60, 80), np.uint8),
        )
        for i in range(5)
    ]
    gt = Trajectory(
        np.array([f.timestamp for f in frames]),
        rng.normal(size=(5, 3)),
        np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)),
    )
    assert write_euroc(tmp_path, frames, rig, gt) == 5
    back = EurocSequence(tmp_path)
    assert len(back) == 5 and back.rig.stereo
    for original, read in zip(frames, back, strict=True):
        np.testing.assert_array_equal(read.image, original.image)
        np.testing.assert_array_equal(read.right, original.right)
        assert read.timestamp == pytest.approx(original.timestamp, abs=1e-9)
    assert back.rig.left == left
    np.testing.assert_allclose(back.rig.T_right_left, T, atol=1e-12)
    np.testing.assert_array_equal(back.groundtruth.positions, gt.positions)


def test_cam_yaml_round_trip_and_orbslam_dialect(tmp_path: Path) -> None:
    T = np.eye(4)
    T[0, 3] = -0.05
    cam = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    rig = CameraRig(cam, 20.0, cam, T)
    mapping = rig_to_mapping(rig)
    back = rig_from_mapping(json.loads(json.dumps(mapping)), "x")
    assert back.left == cam and back.right == cam and back.rate == 20.0
    (tmp_path / "orb.yaml").write_text(
        "%YAML:1.0\nCamera.fx: 500.0\nCamera.fy: 501.0\n"
        "Camera.cx: 320\nCamera.cy: 240\nCamera.k1: 0.1\n"
        "Viewer.PointSize:2\nCamera.fps: 30\n"
    )
    orb = rig_from_mapping(load_yaml(tmp_path / "orb.yaml"), "orb.yaml", (640, 480))
    assert orb.left.fx == 500.0 and orb.left.distortion[0] == 0.1 and orb.rate == 30.0
    with pytest.raises(ConfigError, match="width/height"):
        rig_from_mapping(load_yaml(tmp_path / "orb.yaml"), "orb.yaml")


def test_bad_datasets(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file or folder"):
        open_dataset(tmp_path / "nope")
    (tmp_path / "tum").mkdir()
    (tmp_path / "tum" / "rgb.txt").write_text("1.0 rgb/1.png\n")
    with pytest.raises(InputError, match=r"rgb\.txt:1: image rgb/1.png not found"):
        open_dataset(tmp_path / "tum", camera=tmp_path / "cam.yaml")
    (tmp_path / "tum" / "rgb").mkdir()
    cv2.imwrite(str(tmp_path / "tum" / "rgb" / "1.png"), inspection_scene(40, 50))
    cv2.imwrite(str(tmp_path / "tum" / "rgb" / "0.png"), inspection_scene(40, 50))
    (tmp_path / "tum" / "rgb.txt").write_text("1.0 rgb/1.png\n0.5 rgb/0.png\n")
    (tmp_path / "cam.yaml").write_text("fx: 50\nfy: 50\ncx: 25\ncy: 20\n")
    with pytest.raises(InputError, match="duplicate or unsorted"):
        open_dataset(tmp_path / "tum", camera=tmp_path / "cam.yaml")
    (tmp_path / "imgs").mkdir()
    cv2.imwrite(str(tmp_path / "imgs" / "a.png"), inspection_scene(40, 50))
    with pytest.raises(InputError, match="camera"):
        open_dataset(tmp_path / "imgs")
    folder = open_dataset(tmp_path / "imgs", camera=tmp_path / "cam.yaml", fps=5)
    assert folder.info()["timestamps"] == "assumed from 5 Hz"


def test_video_sequence(tmp_path: Path) -> None:
    from aeroinspect.datasets.media import VideoSink

    with VideoSink(tmp_path / "v.avi", 10.0, 64, 48) as sink:
        for i in range(6):
            sink.write(inspection_scene(48, 64, seed=i))
    (tmp_path / "cam.yaml").write_text("fx: 50\nfy: 50\ncx: 32\ncy: 24\n")
    seq = open_dataset(tmp_path / "v.avi", camera=tmp_path / "cam.yaml")
    assert len(seq) == 6 and seq.info()["rate_hz"] == pytest.approx(10.0)
    assert [f.index for f in seq] == list(range(6)) and seq.frame(4).image.shape == (48, 64, 3)
    with pytest.raises(InputError, match="needs --camera"):
        open_dataset(tmp_path / "v.avi")
