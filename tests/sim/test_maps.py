"""Maps in the simulator (issue 23): a flight saves its map in the vessel's frame; a second
flight from another start hovers until it localises in it, then flies the mission on
poses in that frame."""

import json
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.slam import mapfile
from aeroinspect.trajectory import read_tum

FIRST = "start: [1.3, 0.0, 0.0]\nwaypoints:\n  - [1.8, -0.2, 0.0, 0]\n  - [1.8, 0.2, 0.1, 20]\n"
# 15 cm to the side and 5 cm up, turned 10°: not where the first flight's map began
SECOND = (
    "start: [1.35, 0.15, 0.05]\nstart_yaw: 10\nwaypoints:\n"
    "  - [1.8, -0.2, 0.0, 0]\n  - [1.8, 0.2, 0.1, 20]\n"
)
QUIET = ("--no-video", "--no-detect")


@pytest.mark.slow
def test_a_second_flight_localises_in_the_first_ones_map(run, tmp_path: Path) -> None:
    (tmp_path / "first.yaml").write_text(FIRST)
    (tmp_path / "second.yaml").write_text(SECOND)
    saved = tmp_path / "vessel.aimap"
    one = run("sim", "run", "-o", tmp_path / "one", "--mission", tmp_path / "first.yaml",
              *QUIET, "--save-map", saved, "--loop-closure")  # fmt: skip
    assert one.code == 0, one.err
    s1 = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert s1["map_saved"] == str(saved) and s1["map_loaded"] is None
    assert s1["loops_closed"] == 0  # loop closure on, and a path that never comes back
    m, manifest = mapfile.load_map(saved)
    assert "sim run" in manifest["source"] and len(m.keyframes) >= 2
    # in the vessel's frame: the first keyframe where the camera truly was at take-off
    camera = read_tum(tmp_path / "one" / "groundtruth.txt").positions[0]
    assert np.linalg.norm(m.keyframes[0].T_wc[:3, 3] - camera) < 0.02 and camera[0] > 1.3
    two = run("sim", "run", "-o", tmp_path / "two", "--mission", tmp_path / "second.yaml",
              *QUIET, "--load-map", saved)  # fmt: skip
    assert two.code == 0, two.err
    s2 = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert s2["outcome"] == "completed" and s2["map_loaded"] == str(saved)
    assert s2["loops_closed"] is None  # off
    assert s2["localised_at_s"] is not None  # (within the 5 s FlightConfig allows)
    assert s2["waypoints_within_0.25m_truth"] == 2
    # the VO's poses are in the vessel's frame with no start pose given to it
    assert s2["vo_ate_rmse_m"] < 0.05


def test_a_bad_map_fails_before_the_flight_and_leaves_nothing(run, tmp_path: Path) -> None:
    (tmp_path / "first.yaml").write_text(FIRST)
    bad = tmp_path / "bad.aimap"
    bad.write_bytes(b"PK\x03\x04 truncated")
    out = tmp_path / "flight"
    result = run("sim", "run", "-o", out, "--mission", tmp_path / "first.yaml", *QUIET,
                 "--load-map", bad)  # fmt: skip
    assert result.code == 2 and str(bad) in result.err
    assert len(result.err.strip().splitlines()) == 1 and not out.exists()
