"""Stereo tracking: the still EuRoC drone, a rendered room with known poses, and loss."""

import copy
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import photo_room
from aeroinspect.errors import ConfigError
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.slam.system import VisualOdometry, run_mono, run_stereo
from aeroinspect.slam.tracking import State, TrackerConfig


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_still_euroc_drone(shared_data: Path, frontend: str) -> None:
    """Acceptance: ≥ 100 inlier map points in every frame, drift < 1 cm, never lost."""
    result = run_stereo(open_dataset(shared_data / "euroc_v101_micro"), frontend)
    assert result.lost_at is None and len(result.trajectory) == 50
    assert min(row["inliers"] for row in result.stats) >= 100
    drift = np.linalg.norm(result.trajectory.positions - result.trajectory.positions[0], axis=1)
    assert drift.max() < 0.01


def test_culling_keeps_tracking_with_a_smaller_map(shared_data: Path) -> None:
    sequence = open_dataset(shared_data / "euroc_v101_micro")
    plain = run_stereo(sequence, "orb")
    culled = run_stereo(sequence, "orb", TrackerConfig(culling=True))
    assert culled.lost_at is None and min(row["inliers"] for row in culled.stats) >= 100
    drift = np.linalg.norm(culled.trajectory.positions - culled.trajectory.positions[0], axis=1)
    assert drift.max() < 0.01
    assert culled.stats[-1]["map_points"] < plain.stats[-1]["map_points"]


def test_a_bounded_map_gives_the_same_poses_with_fewer_points(shared_data: Path) -> None:
    """A keyframe every other frame (25 in all), 12 kept: the poses are those of the whole
    map (tracking and local BA read only the newest keyframes), the map is smaller."""
    sequence = open_dataset(shared_data / "euroc_v101_micro")
    often = TrackerConfig(max_keyframe_gap=2)
    whole = run_stereo(sequence, "orb", often)
    with VisualOdometry(sequence.rig, "orb", replace(often, max_keyframes=12)) as vo:
        steps = [vo.process(sequence.frame(i)) for i in range(len(sequence))]
        vo.tracker.finish_mapping()
        bounded = vo.tracker.map
    assert len(bounded.keyframes) == 12 and bounded.keyframes_made == 25
    assert [r.frame for r in bounded.retired] == list(range(0, 26, 2))[:13]
    assert bounded.compactions >= 3
    np.testing.assert_array_equal(
        np.array([s.T_wc[:3, 3] for s in steps]), whole.trajectory.positions
    )
    assert bounded.positions.shape[0] < 0.85 * whole.stats[-1]["map_points"]  # a still drone
    with pytest.raises(ConfigError, match=r"max_keyframes must be 0 .* > 10"):
        TrackerConfig(max_keyframes=10)


@pytest.mark.slow
def test_rendered_room_ate_under_one_percent(shared_data: Path) -> None:
    """Acceptance: stereo RMS ATE under 1 % of the path in a room papered with photographs,
    and (issue 20) no worse than the baseline's 18.2 mm (measured 9.5 mm)."""
    sequence = photo_room(shared_data)
    length = sequence.groundtruth.path_length()
    assert length >= 5.0
    result = run_stereo(sequence, "orb")
    assert result.lost_at is None and len(result.trajectory) == 300
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SE3)
    assert stats.rmse < 0.01 * length and stats.rmse <= 0.0182


@pytest.mark.slow
def test_dark_room_orb_fails_afe_tracks(shared_data: Path) -> None:
    """Acceptance: at intensity × 0.05 + noise σ = 2, ``orb`` loses track or never starts,
    ``afe`` tracks ≥ 95 % of the frames, with an SE(3) RMS ATE no worse than the
    baseline's 34.8 mm (issue 20; measured 17.1 mm)."""
    sequence = photo_room(shared_data, gain=0.05, noise=2.0)
    plain = run_stereo(sequence, "orb")
    assert plain.lost_at is not None or len(plain.trajectory) == 0
    ours = run_stereo(sequence, "afe")
    assert len(ours.trajectory) >= 0.95 * len(sequence)
    stats, *_ = ape(sequence.groundtruth, ours.trajectory, Alignment.SE3)
    assert stats.rmse <= 0.0348


def rows(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]


def test_loss_is_reported_and_the_trajectory_stops(run, tmp_path: Path, wall_sequence) -> None:
    seq = wall_sequence(tmp_path / "seq", 5, dark=range(3, 5))
    out = tmp_path / "traj.txt"
    result = run("slam", "run", seq, "-o", out, "--frontend", "orb")
    assert result.code == 2 and "tracking lost at frame 3" in result.err
    assert len(rows(out)) == 3
    assert run("slam", "run", seq, "-o", out, "--frontend", "orb", "--allow-lost").code == 0


def test_reinit_starts_a_new_map_and_counts_the_reset(run, tmp_path: Path, wall_sequence) -> None:
    import json

    seq = wall_sequence(tmp_path / "seq", 9, dark=range(3, 5))
    out, summary = tmp_path / "traj.txt", tmp_path / "run.json"
    args = ("slam", "run", seq, "-o", out, "--frontend", "orb", "--reinit", "--json", summary)
    result = run(*args, "--stats", tmp_path / "stats.csv")
    assert result.code == 2 and "lost 1 time(s) (frames 3)" in result.err  # still a failure
    record = json.loads(summary.read_text())
    assert record["resets"] == 1 and record["losses"] == [3] and record["tracked"] == 7
    stamps = [float(r.split()[0]) for r in rows(out)]
    assert np.allclose(stamps, 0.05 * np.array([0, 1, 2, 5, 6, 7, 8]))
    positions = np.array([[float(v) for v in r.split()[1:4]] for r in rows(out)])
    # the new map starts at the last tracked pose: the path goes on from frame 2's position
    assert np.linalg.norm(positions[3] - positions[2]) < 0.05
    maps = [line.split(",")[3] for line in (tmp_path / "stats.csv").read_text().splitlines()[1:]]
    assert maps == ["0", "0", "0", "0", "1", "1", "1", "1", "1"]
    assert run(*args, "--allow-lost").code == 0


def test_several_runs_write_numbered_files(run, tmp_path: Path, wall_sequence) -> None:
    import json

    seq = wall_sequence(tmp_path / "seq", 4, dark=range(0))
    out = tmp_path / "traj.txt"
    args = ("slam", "run", seq, "-o", out, "--frontend", "orb")
    result = run(*args, "--runs", "2", "--json", tmp_path / "r.json")
    assert result.code == 0, result.err
    assert not out.exists() and len(rows(tmp_path / "traj_0.txt")) == 4
    assert len(rows(tmp_path / "traj_1.txt")) == 4
    record = json.loads((tmp_path / "r.json").read_text())
    assert [r["seed"] for r in record["runs"]] == [0, 1]
    assert run(*args, "--runs", "0").code == 2


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_monocular_kitti(shared_data: Path, frontend: str) -> None:
    """Acceptance (issue 20): all 51 frames tracked; Sim(3) RMS ATE ≤ 0.5 % of the 60 m
    path (measured 0.039 m `orb`, 0.042 m `afe`: 0.06 %, 0.07 %)."""
    sequence = open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")
    result = run_mono(sequence, frontend)
    assert result.lost_at is None and len(result.trajectory) == 51
    path = np.linalg.norm(np.diff(sequence.groundtruth.positions, axis=0), axis=1).sum()
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SIM3)
    assert path > 55 and stats.rmse <= 0.005 * path


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_monocular_tum(shared_data: Path, frontend: str) -> None:
    """Acceptance (issue 20): ≥ 18 of 20 frames tracked (keypoints undistorted), Sim(3)
    ATE ≤ 10 mm (measured 4.0 mm `orb`, 3.9 mm `afe`; the camera moves 0.47 m)."""
    sequence = open_dataset(shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f")
    result = run_mono(sequence, frontend)
    assert len(result.trajectory) >= 18
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SIM3, max_diff=0.02)
    assert stats.rmse <= 0.010


def test_slam_run_mono_cli(run, shared_data: Path, tmp_path: Path) -> None:
    import json

    result = run(
        "slam",
        "run",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "-o",
        tmp_path / "t.txt",
        "--json",
        tmp_path / "s.json",
        "--frontend",
        "orb",
    )
    assert result.code == 0, result.err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["mode"] == "mono" and summary["ate_alignment"] == "sim3"
    assert summary["tracked"] >= 18 and summary["ate_rmse"] <= 0.03
    stereo = run(
        "slam",
        "run",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "-o",
        tmp_path / "t2.txt",
        "--stereo",
    )
    assert stereo.code == 2 and "no right camera" in stereo.err


def test_ablation_table(run, shared_data: Path, tmp_path: Path) -> None:
    import json

    result = run(
        "slam",
        "ablation",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "--frontends",
        "orb,th",
        "--runs",
        "2",
        "--json",
        tmp_path / "a.json",
    )
    assert result.code == 0, result.err
    assert result.out.splitlines()[0] == "| sequence | orb | th |"
    records = json.loads((tmp_path / "a.json").read_text())["runs"]
    assert len(records) == 4 and {r["method"] for r in records} == {"orb", "th"}
    assert all(r["rmse"] is not None and r["rmse"] < 0.1 for r in records)
    bad = run("slam", "ablation", shared_data / "euroc_v101_micro", "--frontends", "sift")
    assert bad.code == 2 and "unknown front end" in bad.err


def test_frames_of_the_wrong_size_are_one_line_errors(run, tmp_path: Path, wall_sequence) -> None:
    seq = wall_sequence(tmp_path / "seq", 4, dark=range(0))
    frames = sorted((seq / "mav0" / "cam0" / "data").glob("*.png"), key=lambda p: int(p.stem))
    small = np.full((400, 600), 90, np.uint8)
    cv2.imwrite(str(frames[2]), small)
    out = tmp_path / "t.txt"
    result = run("slam", "run", seq, "-o", out, "--frontend", "orb")
    assert result.code == 2 and "frame 2 is (600, 400), the camera is 640×480" in result.err
    assert len(result.err.strip().splitlines()) == 1 and not out.exists()


def _kitti_vo(shared_data: Path):
    """Local BA inline: these tests ask for poses to the centimetre after a jump resting on
    30–40 inliers, and on its thread a BA result that a loaded machine makes a frame
    late changes them (test_mapping.py holds the thread mode to the inline one)."""
    sequence = open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")
    config = TrackerConfig(mapping="inline")
    return sequence, VisualOdometry(sequence.rig, "orb", config, where=str(sequence.path))


def _pose_error(
    T_wc: np.ndarray, truth: np.ndarray, T_ref: np.ndarray, truth_ref: np.ndarray
) -> tuple[float, float]:
    """Metres and degrees between the estimated and true motion from a reference frame
    (the drift accumulated before it does not count)."""
    est, true = np.linalg.inv(T_ref) @ T_wc, np.linalg.inv(truth_ref) @ truth
    dR = Rotation.from_matrix(true[:3, :3].T @ est[:3, :3]).magnitude()
    return float(np.linalg.norm(est[:3, 3] - true[:3, 3])), float(np.degrees(dR))


def test_shuffled_descriptors_are_lost_the_real_ones_tracked(shared_data: Path) -> None:
    """Negative and positive control: the same frame, its descriptors shuffled among its
    keypoints, must be lost; unshuffled it must be tracked."""
    sequence, vo = _kitti_vo(shared_data)
    for i in range(6):
        step = vo.process(sequence.frame(i))
        assert step.state is State.TRACKING
    frame, *_ = vo._prepare(sequence.frame(6))
    perm = np.random.default_rng(0).permutation(len(frame.features))
    shuffled = replace(
        frame, features=replace(frame.features, descriptors=frame.features.descriptors[perm])
    )
    other = copy.deepcopy(vo.tracker)
    lost = other.track(shuffled)
    assert lost.state is State.LOST and lost.T_wc is None and "relocalisation" in lost.how
    tracked = vo.tracker.track(frame)
    assert tracked.state is State.TRACKING and tracked.inliers >= 100
    truth = sequence.groundtruth.matrices()
    metres, degrees = _pose_error(tracked.T_wc, truth[6], step.T_wc, truth[5])
    assert metres < 0.1 and degrees < 1.0


def _after_jump(shared_data: Path, teleport: bool) -> list[tuple[str, float, float]]:
    """Track frames 0–14, then 19–24: a jump of five frames (about 5 m of road). With
    ``teleport`` the frames after the jump carry the timestamps of 15–20, as if no time had
    passed, so the motion model predicts the wrong place. Per frame after the jump: the
    state, and the error (m, °) of the motion since frame 14 against the truth's."""
    sequence, vo = _kitti_vo(shared_data)
    truth = sequence.groundtruth.matrices()
    for i in range(15):
        last = vo.process(sequence.frame(i))
        assert last.state is State.TRACKING
    out = []
    for n, i in enumerate(range(19, 25)):
        frame = sequence.frame(i)
        if teleport:
            frame = replace(frame, timestamp=sequence.frame(15 + n).timestamp)
        step = vo.process(frame)
        if step.state is State.TRACKING:
            out.append(("tracking", *_pose_error(step.T_wc, truth[i], last.T_wc, truth[14])))
        else:
            assert step.T_wc is None and step.row["how"]  # the reason is in the stats row
            out.append((step.state.value, np.nan, np.nan))
    return out


def test_a_jump_of_five_frames_is_tracked_within_3_frames(shared_data: Path) -> None:
    """With the true timestamps the motion model, scaled by the time step, spans the gap:
    within 3 frames after it a pose within 0.1 m and 1° of the truth, and none wrong from
    the first tracked frame on (0.2 m: the ~1 % drift of the frames that follow). The
    first pose after the gap rests on 30–40 inliers; its error was 0.050 m before the
    zero-mean stereo SAD and 0.102 m after (0.090 m by the third frame); 0.072 m with a
    weak motion-model pose searched again through the local map (0.113 m, 0.098 m by the
    third frame, with local BA on its thread)."""
    steps = _after_jump(shared_data, teleport=False)
    tracked = [k for k, (state, *_) in enumerate(steps) if state == "tracking"]
    assert tracked and tracked[0] < 3 and tracked == list(range(tracked[0], len(steps)))
    assert any(m <= 0.1 and d <= 1.0 for _, m, d in steps[:3])
    assert all(m <= 0.2 and d <= 1.0 for _, m, d in steps[tracked[0] :])


def test_a_teleport_never_gives_a_wrong_pose(shared_data: Path) -> None:
    """Frames that arrive as if no time had passed but 5 m further on: the guards refuse
    the motion model's wrong prediction; a frame is either lost or right."""
    steps = _after_jump(shared_data, teleport=True)
    assert steps[0][0] == "lost"
    assert all(state == "lost" or (m <= 0.2 and d <= 1.0) for state, m, d in steps)


@pytest.mark.parametrize("window, initialised", [(100.0, False), (np.inf, True)])
def test_monocular_initialisation_window(shared_data: Path, window: float, initialised) -> None:
    """Frames 0 and 1 of the rendered room lie 1.4 cm apart (true parallax near 0.5°).
    Inside ORB-SLAM's 100 px search window the pair is refused; without it, look-alikes of
    the room's repeated texture far apart along epipolar lines triangulate close to the
    cameras with a spurious parallax and make a map (the control): 1.2 m ATE over 300
    frames before the window, 8 mm after."""
    sequence = photo_room(shared_data)
    vo = VisualOdometry(sequence.rig, "orb", mono=True)
    vo.tracker.init_window = window
    for frame, _ in zip(sequence, range(2), strict=False):
        vo.process(frame)
    assert (vo.tracker.state is State.TRACKING) is initialised


@pytest.mark.parametrize("frontend", ["afe", "learned"])
def test_the_two_images_extracted_at_once_give_the_same_poses(shared_data: Path, frontend):
    """``threads=2`` extracts the right image at the same time (in a worker process, or
    for the learned network on a thread): the features, stereo depth and poses of 12
    KITTI pairs are those of one thread, bit for bit."""
    sequence = open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")
    vos = [VisualOdometry(sequence.rig, frontend, threads=n) for n in (1, 2)]
    for i in range(12):
        one, two = (vo.process(sequence.frame(i)) for vo in vos)
        assert np.array_equal(one.frame.features.xy, two.frame.features.xy)
        assert np.array_equal(one.frame.points_c, two.frame.points_c, equal_nan=True)
        assert one.state is two.state is State.TRACKING
        assert np.array_equal(one.T_wc, two.T_wc)
        assert one.row["right_wait_ms"] == 0.0 <= two.row["right_wait_ms"]
    assert vos[1]._pool is not None and vos[0]._pool is None
    # ORB's right image in a worker process, the learned network's on the thread
    assert (vos[1]._worker is None) == (frontend == "learned") == (vos[1]._right_runner is not None)
    for vo in vos:
        vo.close()


@pytest.fixture(scope="module")
def half_light_glide(tmp_path_factory) -> Path:
    from aeroinspect.sim.glide import Glide, render_glide
    from aeroinspect.sim.render import ImageEffects
    from aeroinspect.sim.world import VesselConfig

    root = tmp_path_factory.mktemp("glide") / "half"
    render_glide(root, Glide(frames=6), VesselConfig(light=0.5), ImageEffects(noise=2.0, seed=1))
    return root


def test_the_first_pose_after_initialisation_is_not_a_wrong_ransac_hypothesis(
    half_light_glide: Path,
) -> None:
    """Frame 1 has no velocity, so no motion guard: on the half-light glide PnP-RANSAC on
    the descriptor matches gave a pose 19 cm off on 46 inliers, and the drone would have
    flown on it. The search from the last pose finds more inliers at the right pose."""
    seq = open_dataset(half_light_glide)
    result = run_stereo(seq, "afe")
    assert result.lost_at is None and len(result.trajectory) == 6
    est = result.trajectory.matrices()
    truth = seq.groundtruth.matrices()
    for i in range(1, 6):
        metres, degrees = _pose_error(est[i], truth[i], est[0], truth[0])
        assert metres < 0.02 and degrees < 1.0, (i, metres, degrees)


@pytest.mark.parametrize("bar", [50, 10_000])
def test_with_no_velocity_the_search_from_the_last_pose_comes_first(
    half_light_glide: Path, bar: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Frame 1 after initialisation: the wide search from the last pose, when the guards
    keep it with ≥ ``reloc_min_inliers`` inliers, is taken without PnP-RANSAC on the
    descriptor matches (which in the rendered room ran all its 2000 iterations, 111 ms);
    below that bar the descriptor matches are tried too, and the better pose kept."""
    from aeroinspect.slam.tracking import StereoTracker

    calls = []
    original = StereoTracker._against_keyframes

    def counted(self, *args, **kwargs):
        calls.append(self._frames)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(StereoTracker, "_against_keyframes", counted)
    seq = open_dataset(half_light_glide)
    vo = VisualOdometry(seq.rig, "afe", replace(TrackerConfig(), reloc_min_inliers=bar))
    steps = [vo.process(seq.frame(i)) for i in range(2)]
    assert steps[1].state is State.TRACKING
    assert steps[1].row["how"].startswith("reference"), steps[1].row["how"]
    assert steps[1].row["inliers"] >= 50
    assert calls == ([] if bar == 50 else [2])
    truth = seq.groundtruth.matrices()
    metres, degrees = _pose_error(steps[1].T_wc, truth[1], steps[0].T_wc, truth[0])
    assert metres < 0.02 and degrees < 1.0
