"""``aeroinspect sim``: a short closed-loop flight, its outputs, the recorded dataset."""

import json
from pathlib import Path

import numpy as np
import pytest

SHORT = "start: [1.3, 0.0, 0.0]\nwaypoints:\n  - [1.8, -0.2, 0.0, 0]\n  - [1.8, 0.2, 0.1, 20]\n"


@pytest.fixture()
def mission(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


def rows(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


@pytest.mark.slow
def test_a_short_flight_on_the_vo_pose_writes_the_report(run, tmp_path: Path, mission) -> None:
    out = tmp_path / "flight"
    args = ("sim", "run", "-o", out, "--mission", mission, "--json", tmp_path / "s.json")
    result = run(*args)
    assert result.code == 0, result.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "s.json").read_text())
    assert summary["outcome"] == "completed" and summary["waypoints_reached"] == 2
    assert summary["waypoints_within_0.25m_truth"] == 2
    assert summary["first_frame_mean_grey"] < 30
    assert summary["frames_tracked"] == summary["frames"]
    assert summary["vo_ate_rmse_m"] < 0.05 and summary["tracking_error_rms_m"] < 0.15
    frames = summary["frames"]
    assert len(rows(out / "groundtruth.txt")) == frames == len(rows(out / "estimate_vo.txt"))
    assert len((out / "stats.csv").read_text().splitlines()) == frames + 1
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 4 and "http" not in page.replace("https://", "")
    assert (out / "left.mp4").stat().st_size > 10_000
    plan = np.loadtxt(out / "plan.csv", delimiter=",", skiprows=1)
    assert plan.shape == (3, 3)


@pytest.mark.slow
def test_record_writes_a_euroc_dataset_the_vo_can_replay(run, tmp_path: Path, mission) -> None:
    data = tmp_path / "rec"
    result = run("sim", "record", "-o", data, "--mission", mission)
    assert result.code == 0, result.err
    info = run("datasets", "info", data, "--json", tmp_path / "i.json")
    assert info.code == 0, info.err
    replay = run("slam", "run", data, "-o", tmp_path / "t.txt", "--json", tmp_path / "r.json")
    assert replay.code == 0, replay.err
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["mode"] == "stereo" and summary["ate_rmse"] < 0.05


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--frontend", "sift"], "unknown front end"),
        (["--light", "0"], "--light must be positive"),
        (["--mission", "nowhere.yaml"], "no such file"),
        (["--mission", "spiral"], "unknown mission"),
        (["--noise", "-1"], "--noise"),
    ],
)
def test_bad_input_is_one_line_and_leaves_nothing(run, tmp_path: Path, args, match) -> None:
    out = tmp_path / "o"
    result = run("sim", "run", "-o", out, *args)
    assert result.code == 2 and match in result.err and len(result.err.splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".*partial*"))


def test_features_table(run, tmp_path: Path) -> None:
    result = run("sim", "features", "--json", tmp_path / "f.json")
    assert result.code == 0, result.err
    table = {r["frontend"]: r for r in json.loads((tmp_path / "f.json").read_text())["rows"]}
    assert set(table) == {"orb", "agcwd", "afe"}
    assert table["orb"]["left_points"] < 500
