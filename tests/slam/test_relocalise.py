"""Relocalisation with no pose to go on (issue 23): the guards that keep a look-alike
out — a confirmation over successive frames, the share of the map in view a pose must
explain (without an IMU's gravity), Lowe's ratio test on whole poses, gravity — and a
start off the mapped path in the rendered vessel, whose identical shell plates make
look-alikes."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.sim.world import VesselConfig
from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.pose import PoseEstimate
from aeroinspect.slam.system import VisualOdometry, _track
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig, _Candidate

CAMERA = StereoCamera(376.0, 376.0, 376.0, 240.0, 0.05, 752, 480)


def _candidate(x: float, inliers: int = 100, yaw: float = 0.0) -> _Candidate:
    """A relocalisation at camera centre (x, 0, 0), turned ``yaw`` rad about y."""
    c, s = np.cos(yaw), np.sin(yaw)
    R_wc = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T_cw = np.eye(4)
    T_cw[:3, :3], T_cw[:3, 3] = R_wc.T, -R_wc.T @ np.array([x, 0.0, 0.0])
    est = PoseEstimate(T_cw, np.ones(inliers, bool), np.eye(6), 0.0)
    ids = np.arange(inliers)
    return _Candidate(ids, ids, est, "relocalised", inliers)


def _confirmations(xs: list[float | None], dt: float = 0.05) -> list[bool | None]:
    """Feed one relocalisation per frame (None: a frame that found none) through the
    confirmation; per frame whether it was confirmed (None where there was none)."""
    tracker = StereoTracker(CAMERA, TrackerConfig())
    out = []
    for i, x in enumerate(xs):
        tracker._frames += 1
        if x is None:
            out.append(None)
            continue
        frame = SimpleNamespace(timestamp=i * dt)
        out.append(tracker._unconfirmed(frame, _candidate(x)) is None)
    return out


def test_three_relocalisations_that_move_as_the_rig_can_are_confirmed() -> None:
    assert _confirmations([0.0, 0.01, 0.02, 0.03]) == [False, False, True, False]


def test_a_pose_that_jumps_starts_the_chain_again() -> None:
    """15 cm in 50 ms after 1 cm: 2.8 m/s gained in a frame, beyond 2 g; the chain keeps
    the last two and the next plausible frame confirms."""
    assert _confirmations([0.0, 0.01, 0.16, 0.17, 0.18]) == [False, False, False, False, True]


def test_a_frame_without_a_relocalisation_breaks_the_chain() -> None:
    assert _confirmations([0.0, 0.01, None, 0.03, 0.04, 0.05]) == [
        False, False, None, False, False, True,
    ]  # fmt: skip


def test_a_turn_beyond_the_angular_limit_is_not_confirmed() -> None:
    """The third pose turned 5° in a frame after none: 1.7 rad/s gained in 50 ms."""
    tracker = StereoTracker(CAMERA, TrackerConfig())
    results = []
    for i, yaw in enumerate([0.0, 0.0, np.radians(5.0)]):
        tracker._frames += 1
        frame = SimpleNamespace(timestamp=i * 0.05)
        results.append(tracker._unconfirmed(frame, _candidate(0.0, yaw=yaw)))
    assert results[-1] is not None and "tentative" in results[-1]


def test_poses_elsewhere_are_told_from_the_same_place() -> None:
    """Lowe's ratio test on poses compares the winner only with poses that would put its
    inliers more than ``search_radius`` px away."""
    tracker = StereoTracker(CAMERA, TrackerConfig())
    rng = np.random.default_rng(0)
    tracker.map.positions = np.column_stack(
        [rng.uniform(-1, 1, 100), rng.uniform(-0.6, 0.6, 100), rng.uniform(2, 4, 100)]
    )
    best = _candidate(0.0)
    assert not tracker._elsewhere(best, _candidate(0.005))  # 5 mm: ~0.6 px
    assert tracker._elsewhere(best, _candidate(0.3))  # 30 cm: ~35 px


def test_a_pose_whose_gravity_is_not_the_imus_is_no_candidate() -> None:
    """A camera looking along world x (z up): level, the IMU's down is the camera's +y; a
    pose rolled 22° about the optical axis (two shell plates of the vessel) is refused,
    one 3° off is not, and without an IMU or a map's up direction nothing is checked."""
    tracker = StereoTracker(CAMERA, TrackerConfig())
    level = _candidate(0.0)
    R_wc = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # x right, y down
    for yaw, refused in ((0.0, False), (np.radians(3.0), False), (np.radians(22.0), True)):
        c, s = np.cos(yaw), np.sin(yaw)
        roll = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])  # about the optical axis
        level.estimate.T_cw[:3, :3] = (R_wc @ roll).T
        assert tracker._tilt(level) is None  # no gravity known
        tracker.up_w, tracker.down_c = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
        assert (tracker._tilt(level) is not None) == refused
        tracker.up_w = tracker.down_c = None


def test_the_share_of_the_map_in_view_is_asked_only_without_gravity() -> None:
    """100 inliers for 1000 map points in view: too little of the map explained for a
    relocalisation with no gravity to go on; with an IMU's gravity and the map's up the
    gravity guard stands in for that test, and the pose passes it."""
    tracker = StereoTracker(CAMERA, TrackerConfig())
    tracker._search = lambda *args, **kw: (None, None, np.arange(1000))  # 1000 in view
    found = _candidate(0.0, inliers=100)
    why = tracker._unexplained(SimpleNamespace(), found)
    assert why is not None and "1000 map points in view" in why
    tracker.up_w, tracker.down_c = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    assert tracker._unexplained(SimpleNamespace(), found) is None


def test_confident_inliers_are_not_asked_of_a_relocalisation_with_gravity() -> None:
    """A relocalisation of 60 inliers of which 6 lie within Hamming 50 (a right pose seen
    from 0.7 m aside, as in the mission's map): refused without gravity (a prediction could
    have made weak look-alikes agree), kept with an IMU's gravity and the map's up; a pose
    from tracking is still asked."""
    rng = np.random.default_rng(0)
    tracker = StereoTracker(CAMERA, TrackerConfig())
    map_desc = rng.integers(0, 256, (60, 32), dtype=np.uint8)
    tracker.map.add_points(rng.normal(size=(60, 3)), map_desc, 0)
    frame_desc = map_desc.copy()
    flip = np.zeros(32, np.uint8)
    flip[:10] = 0xFF  # 80 bits apart
    frame_desc[6:] ^= flip
    frame = SimpleNamespace(timestamp=10.0, features=SimpleNamespace(descriptors=frame_desc))
    found = _candidate(0.0, inliers=60)
    why = tracker._refusal(frame, found, 0.05)
    assert why is not None and "6/60 inliers within Hamming 50" in why
    tracker.up_w, tracker.down_c = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    assert tracker._refusal(frame, found, 0.05) is None
    tracked = _Candidate(found.ids, found.kp, found.estimate, "reference", 60)
    assert "within Hamming 50" in tracker._refusal(frame, tracked, 0.05)


@pytest.fixture(scope="module")
def vessel_map(tmp_path_factory) -> tuple[Path, np.ndarray]:
    """A glide down the vessel (1.2 m, 80 frames) mapped with `learned` and saved; and the
    first camera pose, the map's frame."""
    root = tmp_path_factory.mktemp("vessel")
    glide = Glide(start=(1.0, 0.0, 0.0), heading=0.0, velocity=(0.3, 0.0, 0.0), yaw_rate=0.0,
                  frames=80)  # fmt: skip
    render_glide(root / "map", glide, VesselConfig())
    first = open_dataset(root / "map")
    with VisualOdometry(first.rig, "learned", TrackerConfig(mapping="inline")) as vo:
        _track(first, vo, None)
        vo.save_map(root / "vessel.aimap")
    return root, first.groundtruth.matrices()[0]


def _second_flight(vessel_map, glide: Glide) -> list[tuple[State, float | None]]:
    """Per frame of ``glide`` localising in the saved map: the state and the position
    error (m) where there is a pose."""
    root, T0 = vessel_map
    folder = root / f"start_{glide.start[1]:+.2f}_{glide.start[2]:+.2f}"
    render_glide(folder, glide, VesselConfig())
    seq = open_dataset(folder)
    truth = np.linalg.inv(T0) @ seq.groundtruth.matrices()
    out = []
    with VisualOdometry(seq.rig, "learned", TrackerConfig(mapping="inline")) as vo:
        vo.load_map(root / "vessel.aimap")
        for i, frame in enumerate(seq):
            step = vo.process(frame)
            err = None if step.T_wc is None else np.linalg.norm(step.T_wc[:3, 3] - truth[i][:3, 3])
            out.append((step.state, err))
    return out


@pytest.mark.slow
def test_off_the_mapped_path_the_vessel_gives_a_right_pose_or_none(vessel_map) -> None:
    """Two starts 0.5–0.6 m off the glide. From the first (seed 0's start 4 of
    benchmarks/relocalise.py) the best pose found in most frames is a look-alike 24–51 cm
    off with 54–75 inliers, under a fifth of the map in view: before these guards it was
    taken at frame 0, 43 cm off. From the second (start 2) the right pose is confirmed
    within 3 frames."""
    alias = _second_flight(vessel_map, Glide((2.357, 0.524, 0.136), -13.99,
                                             (0.0, 0.033, -0.064), -0.30, 12))  # fmt: skip
    assert all(err is None or err < 0.05 for _, err in alias), alias
    right = _second_flight(vessel_map, Glide((1.670, -0.528, -0.114), -0.57,
                                             (0.027, 0.011, 0.018), 2.34, 12))  # fmt: skip
    tracked = [k for k, (state, _) in enumerate(right) if state is State.TRACKING]
    assert tracked and tracked[0] <= 3 and all(right[k][1] < 0.05 for k in tracked), right
