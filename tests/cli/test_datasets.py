"""``aeroinspect datasets info``."""

import json
from pathlib import Path


def test_info_describes_euroc(run, shared_data: Path, tmp_path: Path) -> None:
    result = run(
        "datasets", "info", shared_data / "euroc_v101_micro", "--json", tmp_path / "i.json"
    )
    assert result.code == 0, result.err
    assert "euroc (stereo)" in result.out and "752×480" in result.out
    info = json.loads((tmp_path / "i.json").read_text())
    assert info["frames"] == 50 and abs(info["baseline_m"] - 0.110) < 0.002


def test_info_errors_are_one_line(run, tmp_path: Path) -> None:
    result = run("datasets", "info", tmp_path / "missing")
    assert result.code == 2 and result.err.count("\n") == 1 and "no such file" in result.err


def test_intrinsics_from_the_command_line(run, shared_data: Path, tmp_path: Path) -> None:
    result = run(
        "datasets",
        "info",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "--intrinsics",
        "500,501,320,240,0.1,0,0,0",
        "--json",
        tmp_path / "i.json",
    )
    assert result.code == 0, result.err
    info = json.loads((tmp_path / "i.json").read_text())
    assert info["camera"]["fx"] == 500 and info["camera"]["distortion"][0] == 0.1
    assert not info["notes"]
    bad = run(
        "datasets",
        "info",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "--intrinsics",
        "500,501",
    )
    assert bad.code == 2 and "fx,fy,cx,cy" in bad.err


def test_empty_bag_is_one_line(run, tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(tmp_path / "e.bag") as writer:
        writer.add_connection("/img", "sensor_msgs/msg/Image", typestore=store)
    result = run("datasets", "info", tmp_path / "e.bag")
    assert result.code == 2 and result.err.count("\n") == 1 and "no messages" in result.err


def test_render_room_writes_a_readable_dataset(run, shared_data: Path, tmp_path: Path) -> None:
    result = run(
        "datasets",
        "render-room",
        tmp_path / "room",
        "--frames",
        "4",
        "--textures",
        shared_data,
        "--gain",
        "0.5",
        "--noise",
        "1",
    )
    assert result.code == 0, result.err
    info = run("datasets", "info", tmp_path / "room", "--json", tmp_path / "i.json")
    assert info.code == 0
    data = json.loads((tmp_path / "i.json").read_text())
    assert data["frames"] == 4 and data["stereo"] and abs(data["baseline_m"] - 0.05) < 1e-6
    assert data["groundtruth"]["frames_covered"] == 4
    bad = run("datasets", "render-room", tmp_path / "x", "--frames", "1")
    assert bad.code == 2 and not (tmp_path / "x").exists()
