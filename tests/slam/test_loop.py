"""Place recognition and loop closure (issue 23): the vocabulary and its file, the
database, the detector's consistency, the pose graph (SE(3) and Sim(3)), the drift
guard, and the loop closed on a rendered loop mission (stereo, and monocular in Sim(3))
but on neither the rendered room nor KITTI."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.room import photo_room
from aeroinspect.errors import InputError
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.sim.glide import loop_route, render_route
from aeroinspect.slam.geometry import invert
from aeroinspect.slam.loop import (
    LoopCloser,
    LoopConfig,
    _Check,
    _Detector,
    pose_graph,
    scale_of,
    sim3_pose_graph,
    spent,
)
from aeroinspect.slam.places import (
    PlaceDatabase,
    Vocabulary,
    builtin_vocabulary,
    train_vocabulary,
)
from aeroinspect.slam.system import run_mono, run_stereo
from aeroinspect.slam.tracking import TrackerConfig


def _noisy(rng, descriptors: np.ndarray, rate: float) -> np.ndarray:
    """The descriptors with each bit flipped with probability ``rate``."""
    bits = np.unpackbits(descriptors, axis=1)
    return np.packbits(bits ^ (rng.random(bits.shape) < rate), axis=1)


def _flip(rng, centre: np.ndarray, n: int, rate: float) -> np.ndarray:
    return _noisy(rng, np.broadcast_to(centre, (n, 32)), rate)


def test_k_majority_finds_the_clusters_of_binary_descriptors(rng) -> None:
    centres = rng.integers(0, 256, (8, 32), dtype=np.uint8)
    images = [_flip(rng, c, 200, 0.06) for c in centres for _ in range(2)]
    vocab = train_vocabulary(images, k=8, iterations=10, seed=0)
    assert vocab.binary and len(vocab) == 8
    # every descriptor of a centre goes to one word, a different word for each centre
    words = [np.unique(vocab.assign(images[2 * i])) for i in range(8)]
    assert all(len(w) == 1 for w in words)
    assert len({int(w[0]) for w in words}) == 8
    # the majority is the centre itself (each bit flipped in 6 % of the draws)
    dist = np.unpackbits(vocab.words[:, None] ^ centres[None], axis=2).sum(axis=2)
    assert np.all(dist.min(axis=0) == 0)


def test_float_vocabulary_and_tf_idf_scores(rng) -> None:
    centres = rng.normal(size=(6, 16)).astype(np.float32)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)

    def image(i: int) -> np.ndarray:
        d = centres[i] + 0.05 * rng.normal(size=(100, 16)).astype(np.float32)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    vocab = train_vocabulary([image(i) for i in range(6)] * 2, k=6, iterations=20)
    assert vocab.kind == "float"
    a, b, c = vocab.bow(image(0)), vocab.bow(image(0)), vocab.bow(image(3))
    assert a @ b == pytest.approx(1.0, abs=1e-5)
    assert a @ c == pytest.approx(0.0, abs=1e-6)
    db = PlaceDatabase(vocab)
    for key, i in enumerate((1, 0, 3)):
        db.add(10 + key, vocab.bow(image(i)))
    assert db.query(a)[0][0] == 11 and len(db) == 3
    with pytest.raises(InputError, match="descriptors are"):
        vocab.assign(np.zeros((3, 32), np.uint8))


def test_vocabulary_files_round_trip_and_bad_ones_are_refused(tmp_path: Path, run) -> None:
    vocab = builtin_vocabulary("binary")
    path = tmp_path / "v.npz"
    with path.open("wb") as handle:
        vocab.save(handle)
    again = Vocabulary.load(path)
    assert np.array_equal(again.words, vocab.words) and np.array_equal(again.idf, vocab.idf)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:300])
    with pytest.raises(InputError, match=r"bad\.npz: not a readable vocabulary"):
        Vocabulary.load(bad)
    future = tmp_path / "future.npz"
    np.savez(future, format=np.array("aeroinspect-vocabulary"), version=np.array(99),
             words=vocab.words, idf=vocab.idf)  # fmt: skip
    with pytest.raises(InputError, match="version 99 is newer"):
        Vocabulary.load(future)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(InputError, match=r"foreign\.npz: not a readable vocabulary"):
        Vocabulary.load(foreign)
    out = tmp_path / "t.txt"
    result = run("slam", "run", tmp_path, "-o", out, "--loop-closure", "--vocabulary", bad)
    assert result.code == 2 and not out.exists()


def test_a_place_is_a_candidate_only_when_consecutive_keyframes_agree(rng) -> None:
    """A camera going round a ring of 32 scene parts, each keyframe seeing three of
    them (so each overlaps the next two, as a moving camera's keyframes do)."""
    vocab = builtin_vocabulary("binary")
    detector = _Detector(PlaceDatabase(vocab), LoopConfig(consistency=3))
    parts = rng.integers(0, 256, (32, 200, 32), dtype=np.uint8)

    def view(i: int) -> np.ndarray:
        return _noisy(rng, np.concatenate([parts[(i + k) % 32] for k in range(3)]), 0.02)

    found = []
    for key in range(40):
        connected = frozenset(range(max(0, key - 2), key))  # the keyframes it overlaps
        found.append(detector.detect(key, view(key), connected, -1))
    first = next(k for k, c in enumerate(found) if c is not None)
    assert 30 <= first <= 34  # the ring closes at keyframe 32 (it sees keyframe 0's parts)
    assert abs(found[first] - (first - 32)) <= 2  # the keyframe that saw the same parts
    # once connected to it (it observes their points), a place is no candidate
    detector = _Detector(PlaceDatabase(vocab), LoopConfig(consistency=3))
    late = [detector.detect(k, view(k), frozenset(range(0, k)), -1) for k in range(40)]
    assert late == [None] * 40


def _ring(n: int, radius: float = 2.0) -> np.ndarray:
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i, a in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False)):
        poses[i, :3, :3] = Rotation.from_euler("z", a + np.pi / 2).as_matrix()
        poses[i, :3, 3] = radius * np.cos(a), radius * np.sin(a), 0.0
    return poses


def test_the_pose_graph_spreads_a_loop_error_over_the_ring(rng) -> None:
    truth = _ring(40)
    steps = [invert(truth[i]) @ truth[i + 1] for i in range(39)]
    drifted = [truth[0]]
    bias = np.eye(4)
    bias[:3, :3] = Rotation.from_euler("z", 0.004).as_matrix()
    for step in steps:  # odometry that turns a little too much each step
        drifted.append(drifted[-1] @ step @ bias)
    drifted = np.array(drifted)
    odometry = [(i, i + 1, invert(drifted[i]) @ drifted[i + 1]) for i in range(39)]
    loop = (39, 0, invert(truth[39]) @ truth[0])  # the loop measures the truth
    before = np.linalg.norm(drifted[:, :3, 3] - truth[:, :3, 3], axis=1)
    fixed = pose_graph(drifted, [*odometry, loop], 0.01, 0.01)
    after = np.linalg.norm(fixed[:, :3, 3] - truth[:, :3, 3], axis=1)
    assert before.max() > 0.15
    assert after.max() < 0.3 * before.max()
    assert np.allclose(fixed[0], drifted[0], atol=1e-6)  # the first keyframe holds


def test_the_sim3_pose_graph_takes_out_a_monocular_scale_drift() -> None:
    """Monocular odometry round a ring whose map shrinks 1 % a step (its scale drifts):
    the loop measures the newest keyframe's pose in the old map and the scale between
    them. In Sim(3) the graph spreads the drift of scale over the ring, so the positions
    come close to the truth; the first keyframe holds, the last gets the loop's scale."""
    truth = _ring(40)
    steps = [invert(truth[i]) @ truth[i + 1] for i in range(39)]
    drifted, shrink = [truth[0]], 1.0
    for step in steps:
        shrink *= 0.99
        scaled = step.copy()
        scaled[:3, 3] *= shrink
        drifted.append(drifted[-1] @ scaled)
    drifted = np.array(drifted)
    odometry = [(i, i + 1, invert(drifted[i]) @ drifted[i + 1]) for i in range(39)]
    S_39 = truth[39].copy()
    S_39[:3, :3] *= 1.0 / shrink  # old units per unit of the newest keyframe's map
    loop = (39, 0, np.linalg.inv(S_39) @ truth[0])
    before = np.linalg.norm(drifted[:, :3, 3] - truth[:, :3, 3], axis=1)
    fixed = sim3_pose_graph(drifted, [*odometry, loop], 0.01, 0.01, 0.01)
    after = np.linalg.norm(fixed[:, :3, 3] - truth[:, :3, 3], axis=1)
    assert before.max() > 0.5
    assert after.max() < 0.1 * before.max()
    assert np.allclose(fixed[0], drifted[0], atol=1e-6)
    assert np.isclose(scale_of(fixed[39]), 1.0 / shrink, rtol=0.02)
    # SE(3) cannot take it out: the translation edges disagree in length
    rigid_fixed = pose_graph(
        drifted, [*odometry, (39, 0, invert(truth[39]) @ truth[0])], 0.01, 0.01
    )
    assert np.linalg.norm(rigid_fixed[:, :3, 3] - truth[:, :3, 3], axis=1).max() > 2 * after.max()


def test_a_monocular_loop_edge_is_kept_in_the_old_units_once_applied() -> None:
    """The loop measured the newest keyframe's pose in the old map and its scale s; once
    applied, the newest keyframe sits there in the old units, so the edge kept for later
    graphs is the rigid relative pose of the two keyframes, with no scale left."""
    R_n = Rotation.from_euler("xyz", [5, -20, 40], degrees=True).as_matrix()
    T_n, T_m = np.eye(4), np.eye(4)
    T_n[:3, :3], T_n[:3, 3] = R_n, (1.0, 2.0, 0.5)
    T_m[:3, 3] = (0.2, -0.1, 0.3)
    S_n = T_n.copy()
    S_n[:3, :3] *= 1.42  # old units per unit of the newest keyframe's map
    kept = spent(np.linalg.inv(S_n) @ T_m)
    assert np.allclose(kept, invert(T_n) @ T_m) and np.isclose(scale_of(kept), 1.0)


def _check(poses: np.ndarray, loops=()) -> _Check:
    n = len(poses)
    pairs = [(i, i + 1) for i in range(n - 1)]
    return _Check(None, n - 1, 0, None, None, 0, np.eye(4), {}, list(range(n)), poses,
                  pairs, list(loops), n - 1, 0)  # fmt: skip


def test_a_loop_that_disagrees_with_the_odometry_beyond_its_drift_is_refused() -> None:
    closer = LoopCloser(LoopConfig(), "binary", None, TrackerConfig())
    line = np.tile(np.eye(4), (31, 1, 1))
    line[:, 0, 3] = np.linspace(0.0, 3.0, 31)  # 3 m flown from the candidate
    near = line[-1].copy()
    near[0, 3] += 0.05
    assert closer._disagreement(_check(line), 0, near) is None  # 5 cm after 3 m: drift
    far = line[-1].copy()
    far[0, 3] -= 3.3  # the vessel's aliasing: the view 3.3 m back
    why = closer._disagreement(_check(line), 0, far)
    assert why is not None and "drift allows" in why
    # a loop closed before shortens the path through the graph, and the allowance
    loops = [(30, 1, invert(line[30]) @ line[1])]
    later = line[-1].copy()
    later[0, 3] += 0.15
    assert closer._disagreement(_check(line), 0, later) is None
    assert "drift allows" in closer._disagreement(_check(line, loops), 0, later)


@pytest.fixture(scope="module")
def loop_mission(tmp_path_factory) -> Path:
    """One lap of a smaller loop mission (6.8 m, 433 frames), rendered."""
    root = tmp_path_factory.mktemp("loop") / "lap"
    route = loop_route(1, box=(1.2, 3.6, -0.5, 0.5), speed=0.5, yaw_rate=45.0)
    render_route(root, route)
    return root


def _truth_at(sequence, frame: int) -> np.ndarray:
    return _true_pose(sequence, frame)[:3, 3]


def _true_pose(sequence, frame: int) -> np.ndarray:
    gt = sequence.groundtruth
    return gt.matrices()[int(np.argmin(np.abs(gt.timestamps - list(sequence)[frame].timestamp)))]


@pytest.mark.slow
def test_the_loop_mission_closes_its_true_loop_and_the_final_map_is_better(loop_mission) -> None:
    sequence = open_dataset(loop_mission)
    config = TrackerConfig(loop_closure=True)
    closed = run_stereo(sequence, "afe", config)
    open_ = run_stereo(sequence, "afe", replace(config, loop_closure=False))
    assert closed.lost_at is None and len(closed.corrected) == len(sequence)
    assert closed.closures, "no loop closed"
    for loop in closed.closures:  # each a true loop: its measured edge as the truth has it
        a = _true_pose(sequence, loop.keyframe_frame)
        b = _true_pose(sequence, loop.candidate_frame)
        error = np.linalg.inv(np.linalg.inv(a) @ b) @ np.asarray(loop.edge)
        angle = np.degrees(np.arccos(np.clip((np.trace(error[:3, :3]) - 1) / 2, -1, 1)))
        assert np.linalg.norm(error[:3, 3]) <= 0.05 and angle <= 2.0 and loop.inliers >= 50
    # and one where the lap comes back to its start (in a vessel whose places all differ,
    # the same wall seen from 1.4 m apart closes a true loop half way round too)
    assert any(loop.frame > 0.8 * len(sequence) and np.linalg.norm(
        _truth_at(sequence, loop.frame) - _truth_at(sequence, loop.candidate_frame)) < 0.5
        for loop in closed.closures)  # fmt: skip
    err_closed, *_ = ape(sequence.groundtruth, closed.corrected, Alignment.SE3, max_diff=0.02)
    err_open, *_ = ape(sequence.groundtruth, open_.corrected, Alignment.SE3, max_diff=0.02)
    assert err_closed.rmse < err_open.rmse
    # the same run again: the loop thread's results land on the same frames
    again = run_stereo(sequence, "afe", config)
    assert np.array_equal(again.corrected.positions, closed.corrected.positions)


@pytest.mark.slow
def test_a_monocular_lap_closes_in_sim3_and_its_scale_drift_goes(tmp_path: Path) -> None:
    """One lap of the loop mission (10 m, 812 frames) tracked monocular: the map's scale
    drifts (18 cm Sim(3) ATE without closure); where the lap comes back to its start the
    loop is closed in Sim(3), its scale measured from the points the frame sees in both
    maps, and the final map's trajectory is several times closer to the truth. Before the
    drift guard took monocular positions into account, the view down the axis 2.3 m on
    closed a false loop there."""
    render_route(tmp_path / "lap", loop_route(1))
    sequence = open_dataset(tmp_path / "lap")
    config = TrackerConfig(loop_closure=True)
    closed = run_mono(sequence, "afe", config)
    open_ = run_mono(sequence, "afe", replace(config, loop_closure=False))
    assert closed.lost_at is None and closed.closures, "no loop closed"
    for loop in closed.closures:
        gap = _truth_at(sequence, loop.frame) - _truth_at(sequence, loop.candidate_frame)
        assert np.linalg.norm(gap) < 0.5 and loop.frame > 0.8 * len(sequence)
        assert loop.scale > 0  # old map units per new one
    err_closed, *_ = ape(sequence.groundtruth, closed.corrected, Alignment.SIM3, max_diff=0.02)
    err_open, *_ = ape(sequence.groundtruth, open_.corrected, Alignment.SIM3, max_diff=0.02)
    assert err_closed.rmse <= 0.6 * err_open.rmse, (err_closed.rmse, err_open.rmse)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["room", "kitti"])
def test_no_loop_closes_where_the_path_never_comes_back(name: str, shared_data: Path) -> None:
    if name == "room":
        sequence = photo_room(shared_data)
    else:
        sequence = open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")
    config = TrackerConfig(loop_closure=True)
    result = run_stereo(sequence, "afe", config)
    assert result.closures == [] and result.lost_at is None
    mono = run_mono(sequence, "afe", config)  # nor in Sim(3)
    assert mono.closures == [] and mono.lost_at is None
    if name == "kitti":  # and nothing changed: the trajectory is the one without closure
        plain = run_stereo(sequence, "afe", replace(config, loop_closure=False))
        assert np.array_equal(result.trajectory.positions, plain.trajectory.positions)


def test_the_vocabulary_command_trains_one_from_rendered_views(tmp_path: Path, run) -> None:
    out = tmp_path / "v.npz"
    result = run("slam", "vocabulary", "-o", out, "--vessel-views", 3, "--words", 64,
                 "--iterations", 3)  # fmt: skip
    assert result.code == 0, result.err
    vocab = Vocabulary.load(out)
    assert len(vocab) == 64 and vocab.binary
    assert "3 images" in result.out
    empty = run("slam", "vocabulary", "-o", tmp_path / "w.npz")
    assert empty.code == 2 and "no images" in empty.err and not (tmp_path / "w.npz").exists()
