"""The asset frame from an ArUco marker (issue 23): a glide towards the vessel's far end
cap, where a marker hangs, tracked with ``--fiducial``: the trajectory and the saved map
come out in the marker's frame, and a later flight localising in that map flies in it."""

import json
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import ConfigError, InputError
from aeroinspect.slam.fiducial import AssetFrame, Marker, parse_marker
from aeroinspect.trajectory import read_tum

GLIDE = ("--frames", "40", "--heading", "0", "--velocity", "0.3,0,0", "--yaw-rate", "3")


def _errors(trajectory: Path, dataset: Path, T_world_frame: np.ndarray) -> np.ndarray:
    """Position errors (m) of a TUM trajectory against the dataset's truth taken into the
    frame whose pose in the vessel is ``T_world_frame``."""
    truth = open_dataset(dataset).groundtruth
    in_frame = np.linalg.inv(T_world_frame) @ truth.matrices()
    est = read_tum(trajectory)
    k = [int(np.argmin(np.abs(truth.timestamps - t))) for t in est.timestamps]
    return np.linalg.norm(est.positions - in_frame[k][:, :3, 3], axis=1)


def test_a_marker_is_parsed_or_refused() -> None:
    m = parse_marker("7:0.4")
    assert (m.id, m.side, m.dictionary) == (7, 0.4, "DICT_4X4_50")
    assert parse_marker("3:0.2:DICT_APRILTAG_36h11").dictionary == "DICT_APRILTAG_36h11"
    for bad in ("7", "x:0.4", "7:0.4:DICT_9X9", "7:-1"):
        with pytest.raises(ConfigError):
            parse_marker(bad)


def test_no_sighting_is_no_asset_frame() -> None:
    frame = AssetFrame(Marker(7, 0.4), np.array([[376, 0, 376], [0, 376, 240], [0, 0, 1.0]]))
    assert not frame.add(0, np.eye(4), np.full((480, 752), 128, np.uint8))
    with pytest.raises(InputError, match="never seen"):
        frame.transform()


@pytest.mark.slow
def test_poses_and_the_map_come_out_in_the_markers_frame(run, tmp_path: Path) -> None:
    first = tmp_path / "first"
    made = run("sim", "glide", "-o", first, "--start", "3.5,0.2,0.1", *GLIDE,
               "--marker", "7:0.4:0.7:0.3")  # fmt: skip
    assert made.code == 0, made.err
    T_wm = np.array(json.loads((first / "marker.json").read_text())["T_world_marker"])
    saved = tmp_path / "asset.aimap"
    out = run("slam", "run", first, "-o", tmp_path / "one.txt", "--frontend", "afe", "--fiducial",
              "7:0.4", "--save-map", saved, "--json", tmp_path / "one.json")  # fmt: skip
    assert out.code == 0, out.err
    asset = json.loads((tmp_path / "one.json").read_text())["asset"]
    assert asset["sightings"] >= 30 and asset["position_spread_m"] < 0.02
    errors = _errors(tmp_path / "one.txt", first, T_wm)
    assert errors.max() < 0.03  # the marker 2.5–3.5 m away, 0.4 m wide
    # a second flight with no marker in view, 10 cm to the side: in the marker's frame
    second = tmp_path / "second"
    assert run("sim", "glide", "-o", second, "--start", "3.6,0.3,0.1", *GLIDE).code == 0
    again = run("slam", "run", second, "-o", tmp_path / "two.txt", "--frontend", "afe",
                "--load-map", saved)  # fmt: skip
    assert again.code == 0, again.err
    errors = _errors(tmp_path / "two.txt", second, T_wm)
    assert len(errors) >= 30 and errors.max() < 0.04


@pytest.mark.slow
def test_a_marker_never_seen_is_one_line_and_no_output(run, tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    assert run("sim", "glide", "-o", seq, "--frames", "8").code == 0
    result = run("slam", "run", seq, "-o", tmp_path / "t.txt", "--fiducial", "7:0.4")
    assert result.code == 2 and "never seen" in result.err
    assert len(result.err.strip().splitlines()) == 1 and not (tmp_path / "t.txt").exists()
