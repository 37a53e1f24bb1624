"""Local mapping off the tracking path: tracking goes on while bundle adjustment runs, and
the late result is applied to the map, later keyframes and the current pose."""

import copy
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import ConfigError
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.slam import mapping
from aeroinspect.slam.ba import solve
from aeroinspect.slam.system import VisualOdometry, run_stereo
from aeroinspect.slam.tracking import State, TrackerConfig


def _kitti(shared_data: Path):
    return open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")


def test_tracking_goes_on_while_bundle_adjustment_is_held(shared_data: Path) -> None:
    sequence = _kitti(shared_data)
    # the result is due 9 frames after its keyframe: 8 frames tracked while it is held
    vo = VisualOdometry(sequence.rig, "orb", TrackerConfig(mapping_delay=9))
    hold = threading.Event()
    mapper = vo.tracker.mapper
    mapper.hold = hold
    index = 0
    while not mapper.busy:  # up to the first keyframe with a window to optimise
        assert vo.process(sequence.frame(index)).state is State.TRACKING
        index += 1
    problem = copy.deepcopy(mapper.problem)
    before = {kf.id: kf.T_wc.copy() for kf in vo.tracker.map.keyframes}
    held = 0
    for _ in range(8):  # the solver waits on the event; tracking does not wait for it
        step = vo.process(sequence.frame(index))
        index += 1
        assert step.state is State.TRACKING and step.T_wc is not None
        held += 1
    assert held == 8 and mapper.busy and mapper.solved == 0 and mapper.applied == 0
    world = vo.tracker.map
    assert all(np.array_equal(kf.T_wc, before[kf.id]) for kf in world.keyframes if kf.id in before)
    later = [kf for kf in world.keyframes if kf.id not in before]
    later_poses = [kf.T_wc.copy() for kf in later]
    assert later and vo.tracker._ba_pending  # keyframes came while the solver was held

    expected = solve(problem)  # the same problem solved here gives the same optimum
    threading.Timer(0.2, hold.set).start()  # released while the next frame waits for it
    T_before = np.linalg.inv(vo.tracker._T_cw)  # the current pose, against the old map
    vo.tracker._frames += 1
    vo.tracker._collect_mapping()  # what the next frame's tracking does first: it is due
    assert mapper.applied == 1 and mapper.waits == 1
    assert mapper.solved >= 1  # (the pending solve, started now, may be done already)
    by_id = {kf.id: kf for kf in world.keyframes}
    fixed = problem.fixed
    for kid, T in zip(expected.keyframe_ids[fixed:], expected.poses[fixed:], strict=True):
        np.testing.assert_allclose(by_id[int(kid)].T_wc, T, atol=1e-9)
    np.testing.assert_allclose(world.positions[expected.point_ids], expected.points, atol=1e-9)
    newest = int(expected.keyframe_ids[-1])
    C = expected.poses[-1] @ np.linalg.inv(before[newest])
    assert not np.allclose(C, np.eye(4))  # the solve moved something
    for kf, T_old in zip(later, later_poses, strict=True):  # carried along with the window
        np.testing.assert_allclose(kf.T_wc, C @ T_old, atol=1e-9)
    np.testing.assert_allclose(np.linalg.inv(vo.tracker._T_cw), C @ T_before, atol=1e-9)
    assert vo.process(sequence.frame(index)).state is State.TRACKING
    # the solve the later keyframes waited for started when this one was collected
    assert mapper.busy == bool(later)
    vo.tracker.finish_mapping()
    assert not mapper.busy


def test_a_slow_solver_gives_the_same_trajectory(shared_data: Path, monkeypatch) -> None:
    """Results are applied on their frame however long the solver takes (a cold JIT
    cache, a loaded machine): a solver 250 ms slower changes no pose, only the waits."""
    sequence = _kitti(shared_data)
    frames = range(12)

    def poses() -> tuple[list[np.ndarray], int]:
        vo = VisualOdometry(sequence.rig, "orb")
        out = [vo.process(sequence.frame(i)).T_wc for i in frames]
        return out, vo.tracker.mapper.waits

    fast, _ = poses()

    def slow_solve(*args, **kwargs):
        time.sleep(0.25)
        return solve(*args, **kwargs)

    monkeypatch.setattr(mapping, "solve", slow_solve)
    slow, waits = poses()
    assert waits >= 1  # tracking did reach a due frame before the solver was done
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)


def test_threaded_mapping_is_as_accurate_as_inline(shared_data: Path) -> None:
    """The default (thread) against BA at each keyframe on KITTI stereo: every frame
    tracked, ATE within 25 % (or 5 mm) of the inline run's."""
    sequence = _kitti(shared_data)
    inline = run_stereo(sequence, "orb", TrackerConfig(mapping="inline"))
    threaded = run_stereo(sequence, "orb")
    assert threaded.lost_at is None and len(threaded.trajectory) == len(inline.trajectory)
    a = ape(sequence.groundtruth, inline.trajectory, Alignment.SE3)[0].rmse
    b = ape(sequence.groundtruth, threaded.trajectory, Alignment.SE3)[0].rmse
    assert b <= max(1.25 * a, a + 0.005), (a, b)


def test_warm_up_leaves_the_odometry_as_it_was(shared_data: Path) -> None:
    sequence = _kitti(shared_data)
    config = TrackerConfig(mapping="inline")  # bit-reproducible
    poses = []
    for warm in (False, True):
        vo = VisualOdometry(sequence.rig, "orb", config, where=str(sequence.path))
        if warm:
            vo.warm_up()
        poses.append([vo.process(sequence.frame(i)).T_wc for i in range(6)])
        assert vo.losses == [] and vo.tracker.map.keyframes[0].frame == 0
    for cold, warmed in zip(*poses, strict=True):
        np.testing.assert_array_equal(cold, warmed)


_FIRST_FRAMES = """
import sys
from pathlib import Path
from numba.core.dispatcher import Dispatcher
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.slam.system import VisualOdometry

def kernels():
    return [v for m in list(sys.modules.values()) if m and m.__name__.startswith("aeroinspect")
            for v in vars(m).values() if isinstance(v, Dispatcher)]

sequence = open_dataset(Path(sys.argv[1]))
with VisualOdometry(sequence.rig, "afe") as vo:
    vo.warm_up()
    before = {id(k): len(k.overloads) for k in kernels()}
    for frame in sequence:
        vo.process(frame)
    vo.tracker.finish_mapping()
    new = [k.py_func.__name__ for k in kernels() if len(k.overloads) > before.get(id(k), 0)]
print(len(before), vo.tracker.map.keyframes[-1].frame, *new)
"""


def test_after_the_warm_up_the_frames_compile_no_kernel(shared_data: Path) -> None:
    """EuRoC's rig needs rectification: the warm-up's generated pair, made raw for it,
    initialises, tracks and runs a keyframe's BA, so that no compiled kernel of tracking
    or mapping is built for the camera's 50 frames, keyframes among them (run in a fresh
    interpreter: this one has built them for other tests)."""
    import subprocess
    import sys

    path = str(shared_data / "euroc_v101_micro")
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_FRAMES, path], capture_output=True, text=True, check=True
    )
    loaded, last_keyframe, *compiled = out.stdout.split()
    assert int(loaded) > 20, out.stdout  # the kernels were found
    assert int(last_keyframe) > 0, out.stdout  # the frames made a keyframe (and its BA)
    assert compiled == [], compiled


def test_a_weak_motion_model_pose_gets_a_second_opinion(shared_data: Path) -> None:
    """A motion-model hypothesis that explains a fraction of what the last frame did is
    searched again through the local map; one still weak after that gives way to the
    reference-keyframe step. A strong one is kept as it is."""
    sequence = _kitti(shared_data)
    vo = VisualOdometry(sequence.rig, "orb", TrackerConfig(mapping="inline"))
    for i in range(5):
        assert vo.process(sequence.frame(i)).state is State.TRACKING
    tracker = vo.tracker
    frame, *_ = vo._prepare(sequence.frame(5))
    dt = frame.timestamp - tracker._time
    strong, _ = tracker._by_motion(frame, dt)
    assert strong is not None and strong.estimate.inliers >= 0.5 * tracker._last_inliers
    kept, notes = tracker._second_opinion(frame, strong, dt, [])
    assert kept is strong and notes == []
    # a few of its matches, as a bad prediction would leave: the local map recovers
    few = np.flatnonzero(strong.estimate.inlier)[:20]
    weak_est = tracker._pose(frame, strong.estimate.T_cw, strong.ids[few], strong.kp[few])
    weak = type(strong)(strong.ids[few], strong.kp[few], weak_est, "motion", len(few))
    kept, notes = tracker._second_opinion(frame, weak, dt, [])
    assert kept.how == "motion" and kept.estimate.inliers > 5 * weak.estimate.inliers
    assert "local map" in notes[-1]
    # the same few, at a pose turned 5° away: the local map finds nothing there either
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("y", 5, degrees=True).as_matrix()
    off = turn @ weak_est.T_cw
    wrong = type(strong)(weak.ids, weak.kp, replace(weak_est, T_cw=off), "motion", len(few))
    kept, notes = tracker._second_opinion(frame, wrong, dt, [])
    assert kept.how == "reference" and kept.estimate.inliers >= 0.5 * tracker._last_inliers
    assert "the reference step more" in notes[-1]
    between = kept.estimate.T_cw @ np.linalg.inv(strong.estimate.T_cw)
    assert np.linalg.norm(between[:3, 3]) < 0.05  # the reference pose is the strong one's


@pytest.mark.parametrize(
    ("field", "value", "says"),
    [("mapping", "later", "unknown mapping mode"), ("mapping_delay", 0, "mapping delay"),
     ("mapping_delay", 1.5, "mapping delay"), ("mapping_delay", True, "mapping delay")],
)  # fmt: skip
def test_a_bad_mapping_setting_is_a_config_error(field: str, value, says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        TrackerConfig(**{field: value})
