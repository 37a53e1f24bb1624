"""Maps in the onboard runtime (issue 23): a flight saves its map, a later one localises
in it and flies in the first one's world frame; what a map cannot do is refused."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.trajectory import read_tum

FIRST = Glide(start=(1.0, 0.0, 0.0), heading=0.0, velocity=(0.3, 0.0, 0.0), yaw_rate=0.0,
              frames=40)  # fmt: skip


@pytest.mark.slow
def test_a_later_flight_localises_in_the_saved_map_and_flies_in_its_frame(
    run, tmp_path: Path
) -> None:
    """The second flight starts 0.3 m along the first one's path, where the first was
    at frame 20: its poses are in the first flight's frame (its first camera pose), within
    3 cm of the truth there — not at the origin, as a new map would put them."""
    render_glide(tmp_path / "first", FIRST)
    later = replace(FIRST, start=(1.3, 0.0, 0.0), frames=20)
    render_glide(tmp_path / "second", later)
    saved = tmp_path / "vessel.aimap"
    one = run("onboard", "--replay", tmp_path / "first", "--save-map", saved,
              "--json", tmp_path / "one.json")  # fmt: skip
    assert one.code == 0, one.err
    s1 = json.loads((tmp_path / "one.json").read_text())
    assert s1["map_saved"] == str(saved) and saved.is_file() and s1["map_loaded"] is None
    # half speed: relocalisation takes longer than a frame, and how many frames come
    # meanwhile (dropped) depends on this computer
    two = run("onboard", "--replay", tmp_path / "second", "--load-map", saved, "--speed",
              "0.5", "--record", tmp_path / "rec", "--json", tmp_path / "two.json")  # fmt: skip
    assert two.code == 0, two.err
    s2 = json.loads((tmp_path / "two.json").read_text())
    assert s2["map_loaded"] == str(saved) and s2["localised"] is True and s2["losses"] == []
    assert s2["tracked"] >= 3 and s2["resets"] == 0
    assert "localised in it" in two.out
    T0 = open_dataset(tmp_path / "first").groundtruth.matrices()[0]
    truth = open_dataset(tmp_path / "second").groundtruth
    poses = read_tum(tmp_path / "rec" / "poses.txt")
    in_map = np.linalg.inv(T0) @ truth.matrices()
    t_truth = truth.timestamps
    for t, p in zip(poses.timestamps, poses.positions, strict=True):
        k = int(np.argmin(np.abs(t_truth - t)))
        assert np.linalg.norm(p - in_map[k][:3, 3]) < 0.03
    assert np.linalg.norm(poses.positions[0]) > 0.25  # 0.3 m from the map's origin


def test_maps_need_stereo_and_a_bad_map_fails_before_the_camera(
    run, shared_data: Path, tmp_path: Path
) -> None:
    micro = shared_data / "euroc_v101_micro"
    mono = run("onboard", "--replay", micro, "--mono", "--save-map", tmp_path / "m.aimap")
    assert mono.code == 2 and "need stereo" in mono.err
    bad = tmp_path / "bad.aimap"
    bad.write_bytes(b"not a map")
    loaded = run("onboard", "--replay", micro, "--load-map", bad, "--json", tmp_path / "s.json")
    assert loaded.code == 2 and str(bad) in loaded.err and len(loaded.err.strip().splitlines()) == 1
    assert not (tmp_path / "s.json").exists()


@pytest.mark.slow
def test_a_map_of_another_camera_is_one_line(run, shared_data: Path, tmp_path: Path) -> None:
    """EuRoC's map on the simulated camera: refused with one line before any frame."""
    euroc = tmp_path / "euroc.aimap"
    saved = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--save-map", euroc)
    assert saved.code == 0, saved.err
    render_glide(tmp_path / "glide", replace(FIRST, frames=4))
    loaded = run("onboard", "--replay", tmp_path / "glide", "--load-map", euroc)
    assert loaded.code == 2 and str(euroc) in loaded.err
    assert len(loaded.err.strip().splitlines()) == 1
