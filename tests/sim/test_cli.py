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
def test_a_short_flight_on_the_vo_pose_writes_the_report(
    run, browser, tmp_path: Path, mission
) -> None:
    out = tmp_path / "flight"
    args = ("sim", "run", "-o", out, "--mission", mission, "--json", tmp_path / "s.json")
    result = run(*args)
    assert result.code == 0, result.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "s.json").read_text())
    assert summary["outcome"] == "completed" and summary["waypoints_reached"] == 2
    assert summary["waypoints_within_0.25m_truth"] == 2
    assert summary["first_frame_mean_grey"] < 30
    # latency-faithful by default: every frame the VO took was tracked, the others dropped
    assert summary["latency_model"].startswith("latency-faithful")
    assert summary["frames_tracked"] == summary["vo_frames_processed"]
    assert summary["vo_frames_processed"] + summary["vo_frames_dropped"] == summary["frames"]
    assert 0 < summary["latency_ms_median"] <= summary["latency_ms_p95"]
    assert summary["vo_ate_rmse_m"] < 0.05 and summary["tracking_error_rms_m"] < 0.15
    frames = summary["frames"]
    assert len(rows(out / "groundtruth.txt")) == frames
    assert len(rows(out / "estimate_vo.txt")) == summary["frames_tracked"]
    assert len((out / "stats.csv").read_text().splitlines()) == frames + 1
    trace = json.loads((out / "latency.json").read_text())
    assert len(trace["latency_ms"]) == summary["vo_frames_processed"]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 4 and "http" not in page.replace("https://", "")
    assert "coverage map" in page
    images, decoded, _ = browser(out / "report.html")  # the real report in a real browser
    assert images == decoded >= 4
    # the coverage of the wall, from the VO's poses: some of it inspected, most of it not
    assert summary["coverage_frames"] >= summary["frames_tracked"] // 5 - 1
    assert 0 < summary["coverage_inspected_m2"] < 0.5 * summary["coverage_area_m2"]
    assert summary["coverage_footprint_median_mm"] > 0
    assert (out / "left.mp4").stat().st_size > 10_000
    plan = np.loadtxt(out / "plan.csv", delimiter=",", skiprows=1)
    assert plan.shape == (3, 3)


def _dropped(out: Path) -> list[int]:
    lines = (out / "stats.csv").read_text().splitlines()
    header = lines[0].split(",")
    state = header.index("state")
    return [int(r.split(",")[0]) for r in lines[1:] if r.split(",")[state] == "dropped"]


@pytest.mark.slow
def test_latency_is_replayed_slowed_down_or_switched_off(run, tmp_path: Path, mission) -> None:
    """A flight's trace replayed drops the same frames; three times the CPU time drops
    more; lockstep drops none and its poses arrive at once."""
    base = ("sim", "run", "--mission", mission, "--no-video", "--no-detect", "--allow-fail")
    first = tmp_path / "first"
    assert run(*base, "-o", first).code == 0
    again = tmp_path / "again"
    trace = first / "latency.json"
    assert run(*base, "-o", again, "--latency-trace", trace).code == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (first, again))
    assert b["latency_model"].startswith("replayed trace")
    last = min(a["frames"], b["frames"])
    assert [i for i in _dropped(first) if i < last] == [i for i in _dropped(again) if i < last]
    slow = tmp_path / "slow"
    assert run(*base, "-o", slow, "--cpu-factor", "3").code == 0
    c = json.loads((slow / "summary.json").read_text())
    assert c["vo_rate_hz"] < a["vo_rate_hz"] and c["latency_ms_median"] > a["latency_ms_median"]
    locked = tmp_path / "locked"
    assert run(*base, "-o", locked, "--lockstep").code == 0
    d = json.loads((locked / "summary.json").read_text())
    assert d["vo_frames_dropped"] == 0 and d["latency_ms_max"] == 0.0
    assert d["latency_model"].startswith("lockstep")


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
        (["--cpu-factor", "0"], "--cpu-factor must be positive"),
        (["--latency-trace", "nowhere.json"], "nowhere.json: no such latency trace"),
        (["--plates", "marble"], "unknown --plates 'marble'"),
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
