"""Stereo tracking: ORB-SLAM's cascade with guards that refuse a wrong pose.

Per frame (ORB-SLAM's Tracking, stereo case), each step gives a pose or hands on:

1. **Motion model**: predict the pose from the last velocity, scaled by the real time step
   (frames may be dropped), project the local map (points of the last ``local_window``
   keyframes) and match each point to the keypoint of least Hamming distance within
   ``search_radius``·scale px (≤ ``max_hamming`` and, as ORB-SLAM asks, under
   ``search_ratio`` × the second best when that is at the same octave; unique per
   keypoint; the radius widened once). Skipped when there is no velocity: right after
   initialisation or relocalisation a zero-motion prediction is not trusted.
2. **Reference keyframe**: descriptor matching against the newest keyframe's map points
   (ratio ``reference_ratio``), PnP-RANSAC (at most ``pnp_iterations``: under repetitive
   texture two-thirds of the matches may be outliers) and the local map; where the guards
   refuse that, a search by projection within ``wide_radius`` of the predicted (or last)
   pose through PnP-RANSAC and the local map. With no velocity that wide search from
   the last pose comes first, and is kept when well supported.
3. **Relocalisation** against every keyframe the map keeps (:meth:`StereoTracker._relocalise`):
   candidates by how many of their points match, PnP-RANSAC (≥ ``min_pnp_inliers``, as
   ORB-SLAM's 10), pose refinement, a search by projection around the candidate, ≥
   ``reloc_min_inliers``; unambiguous (Lowe's ratio test on whole poses, ``reloc_ratio``)
   and explaining ``reloc_share`` of the map in view (without gravity; with an IMU's
   gravity, of the right roll and pitch instead). With no pose to go on (lost, or
   localising in a loaded map) it is only tentative until ``reloc_confirm``
   relocalisations in successive frames (the next ones also followed from the last by a
   search around its pose) move as the rig can: the change of velocity between them
   within the motion guard's limits below. A vessel is full of look-alikes, and a pose
   that aliases to them jumps from frame to frame: in a saved map of a glide, starts
   0.5 m off it gave poses 43 and 49 cm off the truth, 15 cm apart a frame later.

A pose from any step passes through pose-only optimisation (:func:`optimise_pose`: close
stereo points as 3-D constraints, far ones as bearings, a 6×6 covariance) and is kept only
when it has ≥ ``min_inliers`` inliers (≥ ``reloc_min_inliers``, ORB-SLAM's 50, for a
relocalisation and for the ``reloc_window`` seconds after it), ≥
``min_inlier_ratio`` of the step's candidate matches, ≥ ``min_strong_share`` of the
inliers confident (Hamming ≤ ``strong_hamming``, ORB-SLAM's TH_LOW; about half of true
matches are, almost no look-alikes are: a prediction alone can make weak look-alikes near
the projections consistent; not asked of a relocalisation with gravity, which no
prediction made), and a plausible motion: the change of velocity since the
last frame within ``max_acceleration``·Δt (m/s) and of angular velocity within
``max_angular_acceleration``·Δt (rad/s) — rig settings; skipped where there is no
velocity, and the linear one for monocular maps (their scale is arbitrary).
Otherwise the next step is tried; when none gives a pose the frame is LOST (the reason is
reported) and every later frame tries relocalisation.

A keyframe is made when the inliers fall under ``keyframe_ratio`` of the reference
keyframe's, or every ``max_keyframe_gap`` frames; it adds the unmatched stereo points to
the map. Stereo points closer than ``close_depth_baselines`` are observed in three
coordinates (pose optimisation and bundle adjustment); farther ones, up to
``max_depth_baselines``, as bearings (ORB-SLAM's close/far split). By default the two
limits are equal (80 baselines), so every stereo point is a 3-D constraint: at ORB-SLAM's
40 the 5 cm rig's dark room lost accuracy threefold (see :class:`TrackerConfig`).
"""

from dataclasses import dataclass, field
from enum import Enum

import cv2
import numpy as np

from aeroinspect.errors import ConfigError
from aeroinspect.features import descriptor_matches, descriptor_neighbours, row_distances
from aeroinspect.features._kernels import pairs_within, unique_best_matches
from aeroinspect.features.frame import StereoFrame
from aeroinspect.slam.ba import local_bundle_adjustment, window_problem
from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.geometry import from_rvec, invert, project, rigid
from aeroinspect.slam.loop import LoopCloser, LoopConfig, scale_of
from aeroinspect.slam.map import KeyFrame, Map
from aeroinspect.slam.mapping import MAPPING_MODES, LocalMapper
from aeroinspect.slam.places import descriptor_kind
from aeroinspect.slam.pose import PoseEstimate, optimise_pose
from aeroinspect.slam.upright import upright_ransac, upright_vote


class State(Enum):
    INITIALISING = "initialising"
    TRACKING = "tracking"
    LOST = "lost"


@dataclass(frozen=True)
class TrackerConfig:
    """Tracking settings. ``max_depth_baselines``: stereo points farther than this many
    baselines are not used (at 80 the depth of a 0.2 px-accurate match is still within
    ~5 % at the limit); ``close_depth_baselines``: closer points constrain depth
    (ORB-SLAM's 40; here 80, every stereo point used: at 40 the 5 cm rig's dark room went
    18 → 102 mm, KITTI stereo 0.053/0.033 → 0.040/0.023 m). ``culling``: ORB-SLAM's
    map-point and keyframe culling (:meth:`Map.cull_points`, :meth:`Map.cull_keyframes`);
    off by default because on our test sequences it cost accuracy and time (see the
    README's results). The guards (the module's docstring): ``min_inliers``,
    ``min_inlier_ratio``, ``min_strong_share``, ``reloc_min_inliers`` (ORB-SLAM's 50),
    ``reloc_window`` (s), ``max_acceleration`` (m/s², 2 g: a car braking hard, a
    multirotor's manoeuvre) and ``max_angular_acceleration`` (rad/s²).
    Relocalisation tries the ``reloc_candidates`` keyframes most voted for, each with
    ``reloc_iterations`` of PnP-RANSAC (ORB-SLAM's 300), and its guards are
    ``reloc_ratio``, ``reloc_share`` and ``reloc_confirm`` (1: the first relocalisation
    is taken, as before session 36); where an IMU gives gravity and the map knows its up
    direction (:attr:`StereoTracker.down_c`, :attr:`StereoTracker.up_w`), a pose whose
    gravity is more than ``reloc_gravity_deg`` off the IMU's is no candidate, and
    ``reloc_share`` is not asked (it stands in for gravity where there is none). With
    gravity the candidates are the poses that the frame's stereo keypoints vote for
    (each with its ``reloc_vote`` nearest map points by descriptor, no ratio test;
    :func:`~aeroinspect.slam.upright.upright_vote`), not the keyframes'; over
    ``reloc_vote_points`` map points only those of the most voted keyframes take part
    (0 turns voting off).
    ``weak_motion_ratio``: a motion-model pose with fewer inliers than this share of the
    last frame's is checked against the reference-keyframe step
    (:meth:`StereoTracker._second_opinion`).
    ``ba_fixed_neighbours``: keyframes before the local window that local BA holds fixed
    with their observations of the window's points (ORB-SLAM's fixed keyframes; at 0,
    rendered room stereo 18.4 / 19.1 mm, KITTI monocular `afe` 0.205 m, against 9.5 /
    5.8 mm and 0.042 m at 5). ``ba_solver``: ``schur``, the compiled Schur-complement
    Levenberg–Marquardt, or ``gtsam``, the same problem in GTSAM (:func:`ba.solve`).
    ``ba_reject``: ORB-SLAM's second local-BA pass without the observations that fail
    the χ² gate, which are then erased from their keyframes; off by default: on the
    default mission's frames with noise σ 2 it gave 5.04 / 4.10 cm ATE (seeds 0 / 1)
    against 4.40 / 4.32 cm without it, and 0.74 against 0.72 cm without noise.
    ``mapping``: ``thread``, local BA on a worker thread whose result tracking applies
    ``mapping_delay`` frames after the solve started (:mod:`aeroinspect.slam.mapping`;
    tracking waits there only for a solve not yet finished, so runs are reproducible),
    or ``inline``, at the keyframe itself, before the next frame. With a delay of 1 a
    solve has the next frame's tracking time to finish: on 2 cores it waited at 0 of
    KITTI stereo's 49 solves. ``max_keyframes``: a bounded map, its newest this many
    keyframes kept (:meth:`Map.retire`; 0: unbounded, every keyframe kept, as ORB-SLAM
    keeps them). Without place recognition a drone flying over the same ground keeps
    adding keyframes (one every ~4.5 frames round the rendered room, ~90 KB each with
    their points), so a long flight needs the bound; relocalisation then searches only
    the kept keyframes. ``loop_closure``: place recognition and loop correction on a
    thread of their own (:mod:`aeroinspect.slam.loop`, settings in ``loop``); off by
    default."""

    min_init_points: int = 100
    min_inliers: int = 15
    min_inlier_ratio: float = 0.2
    search_radius: float = 7.0
    local_radius: float = 4.0
    wide_radius: float = 15.0
    max_hamming: int = 100
    search_ratio: float = 0.8
    strong_hamming: int = 50
    min_strong_share: float = 0.2
    reference_ratio: float = 0.7
    local_window: int = 5
    max_depth_baselines: float = 80.0
    close_depth_baselines: float = 80.0
    local_ba: bool = True
    ba_iterations: int = 10
    ba_fixed_neighbours: int = 5
    ba_solver: str = "schur"
    ba_reject: bool = False
    mapping: str = "thread"
    mapping_delay: int = 1
    keyframe_ratio: float = 0.75
    max_keyframe_gap: int = 20
    culling: bool = False
    min_found_ratio: float = 0.25
    keyframe_redundancy: float = 0.9
    reloc_min_inliers: int = 50
    min_pnp_inliers: int = 10
    pnp_iterations: int = 2000
    reloc_window: float = 1.0
    reloc_candidates: int = 10
    reloc_iterations: int = 300
    reloc_ratio: float = 1.5
    reloc_share: float = 0.2
    reloc_confirm: int = 3
    reloc_gravity_deg: float = 5.0
    reloc_vote: int = 5
    reloc_vote_points: int = 200_000
    max_acceleration: float = 20.0
    max_angular_acceleration: float = 20.0
    weak_motion_ratio: float = 0.5
    max_keyframes: int = 0
    loop_closure: bool = False
    loop: LoopConfig = field(default_factory=LoopConfig)

    def __post_init__(self) -> None:
        if self.mapping not in MAPPING_MODES:
            raise ConfigError(
                f"unknown mapping mode {self.mapping!r}: one of {', '.join(MAPPING_MODES)}"
            )
        delay = self.mapping_delay
        if type(delay) is not int or delay < 1:  # (a bool is not a number of frames)
            raise ConfigError(f"mapping delay must be a whole number of frames ≥ 1, got {delay!r}")
        if type(self.reloc_confirm) is not int or self.reloc_confirm < 1:
            raise ConfigError(
                f"reloc_confirm must be a whole number ≥ 1, got {self.reloc_confirm!r}"
            )
        reach = self.local_window + self.ba_fixed_neighbours  # the keyframes local BA reads
        if self.max_keyframes < 0 or 0 < self.max_keyframes <= reach:
            raise ConfigError(
                f"max_keyframes must be 0 (unbounded) or > {reach} (the local window and the"
                f" keyframes local BA holds fixed), got {self.max_keyframes}"
            )


@dataclass(frozen=True)
class TrackResult:
    """``how``: the step that gave the pose (``init``, ``motion``, ``reference``,
    ``relocalised``; why the steps before it failed, in brackets) or, when LOST, why each
    step failed. ``covariance``: 6×6 of (camera centre, world-frame rotation) from the
    pose optimisation (None until tracked). ``velocity``: the camera's linear (m/s, map
    units for monocular maps) and angular (rad/s) velocity in the world frame, from this
    pose and the last one over their time step (None right after initialisation or
    relocalisation, and when lost)."""

    state: State
    T_wc: np.ndarray | None
    matches: int
    inliers: int
    keyframe: bool
    how: str = ""
    covariance: np.ndarray | None = None
    velocity: np.ndarray | None = None

    @property
    def quality(self) -> int:
        """0–100: the inlier share of the candidate matches, times min(1, inliers/100)."""
        if self.state is not State.TRACKING or self.matches == 0:
            return 0
        share = self.inliers / self.matches
        return int(round(100 * min(share, 1.0) * min(1.0, self.inliers / 100)))


@dataclass
class _Motion:
    """World-frame angular (rad/s) and linear (m/s) velocity of the camera."""

    omega: np.ndarray
    v: np.ndarray


@dataclass
class _Candidate:
    ids: np.ndarray
    kp: np.ndarray
    estimate: PoseEstimate
    how: str
    considered: int = 0
    around: int | None = None  # the keyframe (number) a relocalisation found it near


def _centre(T_cw: np.ndarray) -> np.ndarray:
    return -T_cw[:3, :3].T @ T_cw[:3, 3]


def _velocities(old: np.ndarray, new: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """World-frame angular (rad/s) and linear (m/s) velocity between two ``T_cw``."""
    dR = new[:3, :3].T @ old[:3, :3]  # R_wc(new) · R_wc(old)^T
    return cv2.Rodrigues(dR)[0].ravel() / dt, (_centre(new) - _centre(old)) / dt


class StereoTracker:
    mono = False

    def __init__(self, camera: StereoCamera, config: TrackerConfig = TrackerConfig()) -> None:
        self.camera, self.config = camera, config
        self.K = camera.K
        self.map = Map()
        self.state = State.INITIALISING
        self._T_cw: np.ndarray | None = None
        self._motion: _Motion | None = None
        self._time = 0.0
        self._reloc_time = -np.inf
        # relocalisations not yet confirmed, and the frame (count) of the newest
        self._tentative: list[tuple[float, _Candidate]] = []
        self._tentative_frame = -1
        self._ref_inliers = self._last_inliers = 0
        self.mapper = LocalMapper(config.ba_solver, config.ba_reject)
        self._ba_pending = False
        self._frames = 0  # frames given to track(): local mapping's clock
        # localisation in a map made before (ORB-SLAM's localisation mode): no keyframe is
        # added, and the local map is the keyframes around the reference keyframe, the one
        # sharing most points with the last frame, not the newest ones
        self.localisation_only = False
        self._ref_index: int | None = None
        self.loops: LoopCloser | None = None  # made at the first keyframe (its descriptors)
        # monocular: per keyframe id, old map units per unit of its own points and poses
        # relative to it, from Sim(3) loop closures (absent: 1)
        self.keyframe_scale: dict[int, float] = {}
        # gravity: the map's up direction (world frame) where known, and where the IMU
        # says down points in this frame's camera (set before each frame; None: unknown)
        self.up_w: np.ndarray | None = None
        self.down_c: np.ndarray | None = None

    def track(self, frame: StereoFrame) -> TrackResult:
        self._frames += 1
        self._collect_mapping()
        if self.loops is not None:
            self.loops.before_frame(self)
        if self.state is State.INITIALISING:
            return self._initialise(frame)
        dt = frame.timestamp - self._time
        steps = (self._by_motion, self._by_reference, self._relocalise)
        if self.state is State.LOST:
            steps = (self._follow, self._relocalise)
        failures, best = [], (0, 0)
        for step in steps:
            found, why = step(frame, dt)
            if found is not None:
                why = self._refusal(frame, found, dt)
                best = max(best, (found.estimate.inliers, found.considered))
                if why is None and self.state is State.LOST:
                    why = self._unconfirmed(frame, found)
                    if why is not None:  # a pose, not yet confirmed: no other step
                        failures.append(why)
                        break
                if why is None:
                    if found.how == "motion":
                        found, failures = self._second_opinion(frame, found, dt, failures)
                    return self._accept(frame, found, dt, failures)
            failures.append(why)
        self.state = State.LOST
        why = "; ".join(f for f in failures if f)
        return TrackResult(State.LOST, None, best[1], best[0], False, why)

    # -- the cascade -------------------------------------------------------------------

    def _predict(self, dt: float) -> np.ndarray:
        m = self._motion
        R_wc = cv2.Rodrigues(m.omega * dt)[0] @ self._T_cw[:3, :3].T
        c = _centre(self._T_cw) + m.v * dt
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_wc.T, -R_wc.T @ c
        return T

    def _by_motion(self, frame: StereoFrame, dt: float) -> tuple[_Candidate | None, str]:
        if self._motion is None:
            return None, "motion model: no velocity"
        predicted = self._predict(dt)
        ids, kp, in_view = self._search(frame, predicted, self.config.search_radius)
        if len(ids) < 2 * self.config.min_inliers:
            ids, kp, in_view = self._search(frame, predicted, 2 * self.config.search_radius)
        self.map.visible[in_view] += 1
        if len(ids) < self.config.min_inliers:
            return None, f"motion model: {len(ids)} matches"
        return _Candidate(ids, kp, self._pose(frame, predicted, ids, kp), "motion", len(ids)), ""

    def _second_opinion(
        self, frame: StereoFrame, found: _Candidate, dt: float, failures: list[str]
    ) -> tuple[_Candidate, list[str]]:
        """A motion-model pose that explains far fewer points than the last frame did
        (under ``weak_motion_ratio`` of its inliers) may rest on a bad prediction whose
        few matches agree on a wrong pose (a lurch of the vehicle across dropped
        frames). It is searched again through the local map at its optimised pose
        (ORB-SLAM's TrackLocalMap), and if that still leaves it weak, the
        reference-keyframe step, which needs no prediction, is tried: its pose replaces
        the motion model's only when it is not weak itself and has more inliers. (On a
        take-off in the simulated vessel with two of every three frames dropped, the
        motion model gave 46 inliers and a pose 5.8 cm off, the local map then 295 and
        the right pose.)"""
        weak = self.config.weak_motion_ratio * self._last_inliers
        if found.estimate.inliers >= weak:
            return found, failures
        refined = self._local_refine(frame, found, "motion")
        notes = [*failures, f"motion model: {found.estimate.inliers} inliers, local map"]
        if refined.estimate.inliers >= weak:
            return refined, notes
        other, _ = self._by_reference(frame, dt)
        if (
            other is not None
            and self._refusal(frame, other, dt) is None
            and other.estimate.inliers >= weak
            and other.estimate.inliers > refined.estimate.inliers
        ):
            return other, [*notes, f"{refined.estimate.inliers}: the reference step more"]
        return refined, notes

    def _by_reference(self, frame: StereoFrame, dt: float) -> tuple[_Candidate | None, str]:
        """Descriptor matches to the newest keyframe through PnP-RANSAC and the local map,
        and a search by projection within ``wide_radius`` of the predicted (or last) pose,
        whose many outliers PnP-RANSAC sorts out; the one with more inliers is kept.

        With a velocity, the descriptor matches come first and the wide search is made
        only where the guards refuse their pose. Without one (right after initialisation
        or relocalisation, where no motion guard can catch a wrong RANSAC hypothesis) the
        wide search from the last pose comes first, as ORB-SLAM tracks the reference
        keyframe from the last pose: when the guards keep it with at least
        ``reloc_min_inliers`` inliers (the support ORB-SLAM asks of a pose found with no
        prior) it is taken as it is. (On a glide through the vessel at half light, frame 1
        took a RANSAC hypothesis 19 cm off on 46 inliers; the search from the last pose
        gave 78 and the right pose. In the rendered room the descriptor matches of frame 1
        were 218 with 59 inliers, and RANSAC ran its 2000 iterations, 111 ms; the wide
        search found 284 inliers in 365 matches and took 1.6 ms.)"""
        wide: _Candidate | str | None = None
        if self._motion is None:
            wide = self._wide(frame, self._T_cw)
            if (
                not isinstance(wide, str)
                and wide.estimate.inliers >= self.config.reloc_min_inliers
                and self._refusal(frame, wide, dt) is None
            ):
                return wide, ""
        ref = self.map.keyframes[-1 if self._around() is None else self._ref_index]
        found = self._against_keyframes(frame, [ref], self.config.reference_ratio)
        if not isinstance(found, str):
            found = self._local_refine(frame, found, "reference")
            if self._refusal(frame, found, dt) is None and self._motion is not None:
                return found, ""
        if wide is None:
            wide = self._wide(frame, self._predict(dt))
        if isinstance(wide, str):
            if isinstance(found, str):
                return None, f"reference keyframe: {found}; wide search: {wide}"
            return found, ""
        if isinstance(found, str) or wide.estimate.inliers > found.estimate.inliers:
            return wide, ""
        return found, ""

    def _wide(self, frame: StereoFrame, guess: np.ndarray) -> _Candidate | str:
        """The search by projection within ``wide_radius`` of ``guess``, PnP-RANSAC and
        the local map."""
        ids, kp, _ = self._search(frame, guess, self.config.wide_radius)
        wide = self._pnp(frame, ids, kp)
        if isinstance(wide, str):
            return wide
        return self._local_refine(frame, wide, "reference")

    def _relocalise(self, frame: StereoFrame, dt: float) -> tuple[_Candidate | None, str]:
        """Candidates: without gravity, the ``reloc_candidates`` keyframes whose points
        got the most ratio-test matches, each with its neighbours in time through
        PnP-RANSAC and the local map around it; with gravity (an IMU's, and the map's
        up), the poses the frame's keypoints vote for (:meth:`_voted`). The pose with the
        most inliers wins, and only when it is unambiguous: ≥ ``reloc_ratio`` × the
        inliers of the best pose elsewhere (a rival that would put the winner's inliers
        more than ``search_radius`` px away, so that no search from one finds the other)
        — Lowe's ratio test on whole poses. In a vessel of identical plates a start 0.5 m
        off the mapped path found the right pose with 207 inliers against 78 for the best
        look-alike, and where it missed the right one, two look-alikes 7 cm apart with 70
        and 68."""
        kfs = self.map.keyframes
        owner = np.concatenate([np.full((kf.point_ids >= 0).sum(), k) for k, kf in enumerate(kfs)])
        pids = np.concatenate([kf.point_ids[kf.point_ids >= 0] for kf in kfs])
        good = ~self.map.bad[pids]
        owner, pids = owner[good], pids[good]
        if self._gravity and self.config.reloc_vote:
            poses = self._voted(frame, owner, pids)
            why = "relocalisation: no pose voted for"
        else:
            poses, why = self._by_keyframes(frame, owner, pids)
        if not poses:
            return None, why
        poses.sort(key=lambda c: -c.estimate.inliers)
        best, n, cfg = poses[0], poses[0].estimate.inliers, self.config
        if n < cfg.reloc_min_inliers:
            return None, f"relocalisation: {n} inliers"
        unexplained = self._unexplained(frame, best)
        if unexplained is not None:
            return None, unexplained
        rival = next((c for c in poses[1:] if self._elsewhere(best, c)), None)
        if rival is not None and n < cfg.reloc_ratio * rival.estimate.inliers:
            return None, (
                f"relocalisation: ambiguous, {n} inliers against {rival.estimate.inliers} at"
                f" another pose"
            )
        return best, ""

    def _keyframe_votes(
        self, frame: StereoFrame, owner: np.ndarray, pids: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """Each keyframe's ratio-test matches of its points to the frame's keypoints
        (``owner``, ``pids``: the keyframe index and map point of every observation), and
        how many matches there were in all."""
        unique, inverse = np.unique(pids, return_inverse=True)
        pairs, _ = descriptor_matches(
            self.map.descriptors[unique], frame.features.descriptors, 0.75, self.config.max_hamming
        )
        matched = np.zeros(len(unique), bool)
        matched[pairs[:, 0]] = True
        return np.bincount(owner[matched[inverse]], minlength=len(self.map.keyframes)), len(pairs)

    def _by_keyframes(
        self, frame: StereoFrame, owner: np.ndarray, pids: np.ndarray
    ) -> tuple[list[_Candidate], str]:
        """Relocalisation candidates from the keyframes most voted for (ORB-SLAM's way),
        each with its neighbours in time: descriptor matches, PnP-RANSAC and the local
        map; a reason where none is left."""
        kfs = self.map.keyframes
        votes, matches = self._keyframe_votes(frame, owner, pids)
        if matches < self.config.min_inliers:
            return [], f"relocalisation: {matches} matches in the map"
        order = np.argsort(-votes, kind="stable")[: self.config.reloc_candidates]
        poses, why = [], "relocalisation: no candidate"
        for k in order:
            if votes[k] < self.config.min_pnp_inliers:
                break
            near = kfs[max(0, k - 1) : k + 2]  # the candidate and its neighbours in time
            found = self._against_keyframes(
                frame, near, 0.75, self.config.reloc_iterations, upright=True
            )
            if isinstance(found, str):
                why = f"relocalisation: {found}"
                continue
            found = self._local_refine(frame, found, "relocalised", around=int(k))
            found.around = int(k)
            tilt = self._tilt(found)
            if tilt is not None:
                why = f"relocalisation: gravity {tilt:.0f}° off the IMU's"
                continue
            poses.append(found)
        return poses, why

    def _voted(self, frame: StereoFrame, owner: np.ndarray, pids: np.ndarray) -> list[_Candidate]:
        """Relocalisation candidates where gravity is known, for a texture that repeats:
        each stereo keypoint's ``reloc_vote`` nearest map points by descriptor (no ratio
        test: the right one is often second or third) vote for poses with the known
        vertical (:func:`~aeroinspect.slam.upright.upright_vote`), and each peak's voters
        are optimised into a pose and searched against the local map around the keyframe
        that observes most of them. In the mission's map, with the keypoints of a start
        0.5 m or more off the path only 1–8 % right as first neighbours, the strongest
        peak lay within 8 cm and 2° of the truth in the first frames of 11 of 15 starts
        (of the others, one 3.3 m off, one tile of the texture along the shell; one
        with 12 stereo keypoints).
        ``owner``, ``pids``: the keyframe (index) and map point of every observation.
        Over ``reloc_vote_points`` map points, only those of the keyframes with the most
        ratio-test matches take part."""
        cfg = self.config
        stereo = np.flatnonzero(np.isfinite(frame.points_c[:, 2]))
        if len(stereo) < cfg.min_inliers:
            return []
        points = np.unique(pids)
        if len(points) > cfg.reloc_vote_points:  # the points of the most voted keyframes
            votes, _ = self._keyframe_votes(frame, owner, pids)
            order = np.argsort(-votes, kind="stable")
            counts = np.bincount(owner, minlength=len(votes))[order]
            keep = order[: max(1, int(np.searchsorted(np.cumsum(counts), cfg.reloc_vote_points)))]
            points = np.unique(pids[np.isin(owner, keep)])
        pairs, _ = descriptor_neighbours(
            frame.features.descriptors[stereo], self.map.descriptors[points], cfg.reloc_vote,
            cfg.max_hamming,
        )  # fmt: skip
        kp, ids = stereo[pairs[:, 0]], points[pairs[:, 1]]
        out = []
        for peak in upright_vote(
            self.map.positions[ids], frame.points_c[kp], kp, np.asarray(self.up_w, float),
            np.asarray(self.down_c, float), min_votes=cfg.min_pnp_inliers,
        ):  # fmt: skip
            m_ids, m_kp = ids[peak.members], kp[peak.members]
            est = self._pose(frame, peak.T_cw, m_ids, m_kp)
            around = int(np.bincount(owner[np.isin(pids, m_ids)]).argmax())
            found = self._local_refine(
                frame, _Candidate(m_ids, m_kp, est, "", len(m_ids)), "relocalised", around=around
            )
            found.around = around
            if self._tilt(found) is None:
                out.append(found)
        return out

    def _unexplained(self, frame: StereoFrame, found: _Candidate) -> str | None:
        """Why a relocalisation explains too little of the map in view (None: enough):
        its inliers must be ≥ ``reloc_share`` of the local map points that project into
        the image at its pose. (Off the mapped path in the vessel, right poses explained
        21–30 % of them, look-alikes 7–14 %.) Where gravity is known (an IMU's, and the
        map's up) the test is not made: the look-alikes it keeps out are the vessel rolled
        by whole plates, which the gravity guard (:meth:`_tilt`) refuses outright, while
        right poses from further off the path explain less — in the mission's map 15–17 %
        from 0.5–0.8 m aside, where the change of viewpoint loses most matches."""
        if self._gravity:
            return None
        n, share = found.estimate.inliers, self.config.reloc_share
        visible = len(
            self._search(frame, found.estimate.T_cw, self.config.local_radius, found.around)[2]
        )
        if n < share * visible:
            return f"relocalisation: {n} inliers for {visible} map points in view < {share:.0%}"
        return None

    def _follow(self, frame: StereoFrame, dt: float) -> tuple[_Candidate | None, str]:
        """The newest tentative relocalisation, if the last frame made it, followed into
        this frame: a search by projection within ``wide_radius`` of its pose,
        PnP-RANSAC and the local map around its keyframe; it must explain as much of
        the map as a relocalisation (:meth:`_unexplained`)."""
        if not self._tentative or self._tentative_frame != self._frames - 1:
            return None, ""
        last = self._tentative[-1][1]
        ids, kp, _ = self._search(frame, last.estimate.T_cw, self.config.wide_radius, last.around)
        found = self._pnp(frame, ids, kp, upright=True)
        if isinstance(found, str):
            return None, f"following the tentative relocalisation: {found}"
        found = self._local_refine(frame, found, "relocalised", around=last.around)
        found.around = last.around
        tilt = self._tilt(found)
        if tilt is not None:
            return None, f"following the tentative relocalisation: gravity {tilt:.0f}° off"
        why = self._unexplained(frame, found)
        return (None, why) if why is not None else (found, "")

    def _tilt(self, found: _Candidate) -> float | None:
        """How far (deg) the pose's gravity is from the IMU's, when over
        ``reloc_gravity_deg`` (None: within it, or gravity unknown). A vessel looks alike
        when rolled by a whole number of shell plates about its axis: in a saved map a
        re-inspection's start relocalised 22° rolled, 16 cm off, on 248 inliers."""
        if not self._gravity:
            return None
        down = found.estimate.T_cw[:3, :3] @ -np.asarray(self.up_w, float)
        cos = float(np.clip(down @ self.down_c / np.linalg.norm(self.down_c), -1.0, 1.0))
        tilt = float(np.degrees(np.arccos(cos)))
        return tilt if tilt > self.config.reloc_gravity_deg else None

    def _elsewhere(self, best: _Candidate, other: _Candidate) -> bool:
        """Whether ``other``'s pose moves the median inlier of ``best`` by more than
        ``search_radius`` px in the image."""
        pts = self.map.positions[best.ids[best.estimate.inlier]]
        uv1, _ = project(best.estimate.T_cw, pts, self.K)
        uv2, _ = project(other.estimate.T_cw, pts, self.K)
        return bool(np.median(np.linalg.norm(uv1 - uv2, axis=1)) > self.config.search_radius)

    def _unconfirmed(self, frame: StereoFrame, found: _Candidate) -> str | None:
        """Why a relocalisation from no prior is not yet a pose (None: confirmed): it
        must be the last of ``reloc_confirm`` relocalisations in successive frames whose
        velocities change as the motion guard allows (``max_acceleration``,
        ``max_angular_acceleration``); the oldest is dropped when they do not."""
        chain = self._tentative if self._tentative_frame == self._frames - 1 else []
        chain = [*chain, (frame.timestamp, found)]
        if len(chain) >= 3 and not self._plausible(chain[-3:]):
            chain = chain[-2:]
        self._tentative, self._tentative_frame = chain, self._frames
        if len(chain) < self.config.reloc_confirm:
            return f"relocalisation: tentative {len(chain)}/{self.config.reloc_confirm}"
        self._tentative = []
        return None

    def _plausible(self, chain: list[tuple[float, _Candidate]]) -> bool:
        """Whether poses at successive times move as the rig can: the change of each
        velocity between them within the motion guard's limits."""
        cfg = self.config
        times = np.array([t for t, _ in chain])
        T = [c.estimate.T_cw for _, c in chain]
        vel = [_velocities(T[k - 1], T[k], times[k] - times[k - 1]) for k in range(1, len(T))]
        for k in range(1, len(vel)):
            dt = (times[k + 1] - times[k - 1]) / 2
            if np.linalg.norm(vel[k][0] - vel[k - 1][0]) > cfg.max_angular_acceleration * dt:
                return False
            if (
                not self.mono
                and np.linalg.norm(vel[k][1] - vel[k - 1][1]) > cfg.max_acceleration * dt
            ):
                return False
        return True

    def _against_keyframes(
        self,
        frame: StereoFrame,
        kfs: list[KeyFrame],
        ratio: float,
        iterations: int = 0,
        upright: bool = False,
    ) -> _Candidate | str:
        """Descriptor matches of the frame to the points of ``kfs`` (ratio test),
        PnP-RANSAC (``iterations``; 0: ``pnp_iterations``) and pose optimisation; a
        reason when it fails."""
        ids_all = np.unique(np.concatenate([kf.point_ids[kf.point_ids >= 0] for kf in kfs]))
        ids_all = ids_all[~self.map.bad[ids_all]]
        pairs, _ = descriptor_matches(
            self.map.descriptors[ids_all],
            frame.features.descriptors,
            ratio=ratio,
            max_distance=self.config.max_hamming,
        )
        if len(pairs) < self.config.min_inliers:
            return f"{len(pairs)} matches"
        return self._pnp(frame, ids_all[pairs[:, 0]], pairs[:, 1], iterations, upright)

    def _pnp(
        self,
        frame: StereoFrame,
        ids: np.ndarray,
        kp: np.ndarray,
        iterations: int = 0,
        upright: bool = False,
    ) -> _Candidate | str:
        """PnP-RANSAC (EPnP) and the pose optimisation; with ``upright`` (relocalisation,
        no pose to go on) and gravity known (an IMU's, and the map's up), also RANSAC over
        pairs of stereo points with that vertical
        (:func:`~aeroinspect.slam.upright.upright_ransac`), the better kept."""
        if len(ids) < self.config.min_inliers:
            return f"{len(ids)} matches"
        iterations = iterations or self.config.pnp_iterations
        xy = frame.features.xy[kp].astype(np.float64)
        hypotheses = []
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            self.map.positions[ids],
            xy,
            self.K,
            None,
            reprojectionError=3.0,
            iterationsCount=iterations,
            confidence=0.999,
            flags=cv2.SOLVEPNP_EPNP,
        )
        if ok and inl is not None and len(inl) >= self.config.min_pnp_inliers:
            hypotheses.append((from_rvec(rvec, tvec), inl.ravel()))
        if upright and self._gravity:
            found = upright_ransac(
                self.map.positions[ids], frame.points_c[kp], xy, self.K,
                np.asarray(self.up_w, float), np.asarray(self.down_c, float), iterations,
            )  # fmt: skip
            if found is not None and found[1].sum() >= self.config.min_pnp_inliers:
                hypotheses.append((found[0], np.flatnonzero(found[1])))
        if not hypotheses:
            return f"PnP-RANSAC failed on {len(ids)} matches"
        best = None
        for T, inl in hypotheses:
            found = self._optimised(frame, T, ids, kp, inl)
            if best is None or found.estimate.inliers > best.estimate.inliers:
                best = found
        return best

    def _optimised(
        self, frame: StereoFrame, T: np.ndarray, ids: np.ndarray, kp: np.ndarray, inl: np.ndarray
    ) -> _Candidate:
        """A RANSAC pose optimised on every match, and on RANSAC's inliers ``inl`` alone:
        with most matches wrong the first can leave the right pose (in the vessel, 37 of
        101 inliers 7 mm from the truth ended 3.3 m away with 3)."""
        est = self._pose(frame, T, ids, kp)
        if est.inliers < len(inl):
            alone = self._pose(frame, T, ids[inl], kp[inl])
            if alone.inliers > est.inliers:
                return _Candidate(ids[inl], kp[inl], alone, "", len(ids))
        return _Candidate(ids, kp, est, "", len(ids))

    def _local_refine(
        self, frame: StereoFrame, found: _Candidate, how: str, around: int | None = None
    ) -> _Candidate:
        """The local map searched by projection at a step's pose (``search_radius``,
        then ``local_radius``), optimised after each search; the step's own matches are
        kept when that finds fewer inliers."""
        best = _Candidate(found.ids, found.kp, found.estimate, how, found.considered)
        for radius in (self.config.search_radius, self.config.local_radius):
            T_cw = best.estimate.T_cw
            ids, kp, _ = self._search(frame, T_cw, radius, around)
            if len(ids) >= self.config.min_inliers:
                est = self._pose(frame, T_cw, ids, kp)
                if est.inliers >= best.estimate.inliers:
                    best = _Candidate(ids, kp, est, how, len(ids))
        return best

    # -- guards and acceptance ---------------------------------------------------------

    @property
    def _gravity(self) -> bool:
        """Whether gravity is known: the frame's (an IMU's ``down_c``) and the map's up."""
        return self.up_w is not None and self.down_c is not None

    def _refusal(self, frame: StereoFrame, found: _Candidate, dt: float) -> str | None:
        """Why a step's pose is refused (None: kept). A relocalisation with gravity (the
        voted poses, and those followed from them) is not asked for confident inliers:
        the guard is for poses a prediction found, whose weak look-alikes near the
        projections can agree, while a voted pose comes from no prediction and has the
        IMU's roll and pitch; and off the mapped path its true matches are seldom
        confident (in the mission's map, 0.7 m aside, 1–10 % of a right pose's 50–80
        inliers were within Hamming 50, frame after frame)."""
        cfg, est = self.config, found.estimate
        n, now = est.inliers, frame.timestamp
        minimum = (
            cfg.reloc_min_inliers if now - self._reloc_time < cfg.reloc_window else cfg.min_inliers
        )
        if found.how == "relocalised":
            minimum = cfg.reloc_min_inliers
        if n < minimum:
            return f"{found.how}: {n} inliers < {minimum}"
        if n < cfg.min_inlier_ratio * found.considered:
            return f"{found.how}: {n}/{found.considered} inliers < {cfg.min_inlier_ratio:.0%}"
        if not (found.how == "relocalised" and self._gravity):
            inl = est.inlier
            dist = row_distances(
                self.map.descriptors[found.ids[inl]], frame.features.descriptors[found.kp[inl]]
            )
            strong = int(np.sum(dist <= cfg.strong_hamming))
            if strong < cfg.min_strong_share * n:
                return (
                    f"{found.how}: {strong}/{n} inliers within Hamming {cfg.strong_hamming}"
                    f" < {cfg.min_strong_share:.0%}"
                )
        if self._motion is None or found.how == "relocalised" or dt <= 0:
            return None
        omega, v = self._velocities(est.T_cw, dt)
        dw = float(np.linalg.norm(omega - self._motion.omega))
        if dw > cfg.max_angular_acceleration * dt:
            return f"{found.how}: angular velocity jumped {dw:.2f} rad/s in {dt:.3f} s"
        if not self.mono:
            dv = float(np.linalg.norm(v - self._motion.v))
            if dv > cfg.max_acceleration * dt:
                return f"{found.how}: velocity jumped {dv:.2f} m/s in {dt:.3f} s"
        return None

    def _velocities(self, T_cw: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return _velocities(self._T_cw, T_cw, dt)

    def _accept(
        self, frame: StereoFrame, found: _Candidate, dt: float, failures: list[str]
    ) -> TrackResult:
        est = found.estimate
        inlier = est.inlier
        ids, kp = found.ids, found.kp
        self.map.found[ids[inlier]] += 1
        if found.how == "relocalised" or self.state is State.LOST or dt <= 0:
            self._motion = None
            if found.how == "relocalised":
                self._reloc_time = frame.timestamp
        else:
            self._motion = _Motion(*self._velocities(est.T_cw, dt))
        self.state = State.TRACKING
        self._T_cw, self._time = est.T_cw, frame.timestamp
        n_in = self._last_inliers = est.inliers
        keyframe = not self.localisation_only and (
            n_in < self.config.keyframe_ratio * self._ref_inliers
            or frame.index - self.map.keyframes[-1].frame >= self.config.max_keyframe_gap
        )
        if self.localisation_only:
            self._update_reference(ids[inlier], found.around)
        if keyframe:
            self._insert_keyframe(frame, ids[inlier], kp[inlier])
        if self.loops is not None:
            self.loops.after_pose(self, frame, ids[inlier], kp[inlier])
        return TrackResult(
            State.TRACKING,
            invert(self._T_cw),
            found.considered,
            n_in,
            keyframe,
            found.how + (f" ({'; '.join(failures)})" if failures else ""),
            est.covariance,
            None if self._motion is None else np.concatenate([self._motion.v, self._motion.omega]),
        )

    def _initialise(self, frame: StereoFrame) -> TrackResult:
        if frame.has_depth.sum() < self.config.min_init_points:
            return TrackResult(State.INITIALISING, None, 0, 0, False)
        self._T_cw, self._time, self._motion = np.eye(4), frame.timestamp, None
        self._insert_keyframe(frame, np.zeros(0, np.int64), np.zeros(0, np.int64))
        self.state = State.TRACKING
        n = self._last_inliers = int(frame.has_depth.sum())
        return TrackResult(State.TRACKING, np.eye(4), n, n, True, "init", np.zeros((6, 6)))

    fixed_keyframes = 1  # stereo: the oldest keyframe of the window fixes the gauge
    min_observers = 2  # keyframes; ORB-SLAM counts a stereo observation twice and asks > 3

    def _keyframe(self, frame: StereoFrame, kp: np.ndarray, ids: np.ndarray) -> KeyFrame:
        """A keyframe at the current pose whose keypoints ``kp`` observe map points ``ids``
        (``u_right`` is NaN for keypoints without stereo depth)."""
        point_ids = np.full(len(frame.features), -1, np.int64)
        point_ids[kp] = ids
        feats = frame.features
        u_right = self._u_right(frame)
        self.map.next_keyframe_id += 1
        return KeyFrame(
            self.map.next_keyframe_id - 1,
            frame.index,
            frame.timestamp,
            invert(self._T_cw),
            point_ids,
            feats.xy.astype(np.float64),
            feats.scale.astype(np.float64),
            u_right,
            feats.descriptors,
        )

    def _insert_keyframe(self, frame: StereoFrame, ids: np.ndarray, kp: np.ndarray) -> None:
        kf = self._keyframe(frame, kp, ids)
        self._new_points(frame, kf)
        self.map.keyframes.append(kf)
        self._ref_inliers = int((kf.point_ids >= 0).sum())
        if self.config.culling:
            self.map.cull_points(kf.id, self.min_observers, self.config.min_found_ratio)
            self.map.cull_keyframes(
                self.config.local_window, self.fixed_keyframes, self.config.keyframe_redundancy
            )
        self._bound_map()
        if self.config.loop_closure:
            if self.loops is None:
                kind = descriptor_kind(kf.descriptors)
                self.loops = LoopCloser(self.config.loop, kind, self.camera, self.config)
            self.loops.keyframe(self.map, self._frames)
        if not self.config.local_ba:
            return
        if self.config.mapping == "inline":
            local_bundle_adjustment(
                self.map,
                self.camera,
                self.config.local_window,
                self.config.ba_iterations,
                self.fixed_keyframes,
                self.config.ba_fixed_neighbours,
                self.config.ba_solver,
                self.config.ba_reject,
                self._anchored(),
            )
            self._T_cw = invert(self.map.keyframes[-1].T_wc)
        elif self.mapper.busy:  # optimised by the next solve, once this one is collected
            self._ba_pending = True
        else:
            self._start_mapping()

    def _bound_map(self) -> None:
        """Retire the keyframes beyond ``max_keyframes`` (:meth:`Map.retire`), when no
        local BA is in flight (its problem holds point ids that a compaction renumbers)."""
        if self.config.max_keyframes and not self.mapper.busy:
            self.map.retire(self.config.max_keyframes)

    def _start_mapping(self) -> None:
        cfg = self.config
        problem = window_problem(
            self.map,
            self.camera,
            cfg.local_window,
            cfg.ba_iterations,
            self.fixed_keyframes,
            cfg.ba_fixed_neighbours,
            self._anchored(),
        )
        if problem is not None:
            self.mapper.submit(self.map, problem, self._frames + cfg.mapping_delay)

    def _collect_mapping(self, at: int | None = None) -> None:
        """Apply the local BA due at this frame (waiting for it only if it is not done):
        the current pose and the velocity move with the window's newest keyframe; start
        the solve a keyframe inserted meanwhile is waiting for."""
        C = self.mapper.collect(self.map, self._frames if at is None else at)
        if C is not None:
            self._correct(C)
        if self._ba_pending and not self.mapper.busy:
            self._ba_pending = False
            self._bound_map()  # (a keyframe inserted while BA ran could not)
            self._start_mapping()

    def _anchored(self) -> np.ndarray | None:
        """The old points loop closures fused into the map (local BA holds the keyframes
        that made them fixed); None without loop closure."""
        return None if self.loops is None else self.loops.fused_points(self.map)

    def _correct(self, C: np.ndarray) -> None:
        """Carry the current pose and velocity along with a correction ``C`` of the map
        (world to world) made by local BA or a loop closure."""
        if self._T_cw is None:
            return
        scale = scale_of(C)
        if abs(scale - 1.0) > 1e-9:  # a similarity (a monocular loop): scale the velocity
            self._T_cw = invert(rigid(C @ invert(self._T_cw)))
            if self._motion is not None:
                R = C[:3, :3] / scale
                self._motion = _Motion(R @ self._motion.omega, scale * R @ self._motion.v)
            return
        self._T_cw = invert(C @ invert(self._T_cw))
        if self._motion is not None:
            R = C[:3, :3]
            self._motion = _Motion(R @ self._motion.omega, R @ self._motion.v)

    def finish_mapping(self) -> None:
        """Wait for local mapping, and a loop correction under way, to finish and apply
        them (the end of a sequence, before the map is read or saved)."""
        while self.mapper.busy:
            self._collect_mapping(at=self.mapper.due)
        if self.loops is not None:
            self.loops.finish(self)

    def _new_points(self, frame: StereoFrame, kf: KeyFrame) -> None:
        """Stereo: every keypoint with depth that no map point claims becomes a point."""
        new = frame.has_depth & (kf.point_ids < 0)
        world = frame.points_c[new] @ kf.T_wc[:3, :3].T + kf.T_wc[:3, 3]
        kf.point_ids[new] = self.map.add_points(world, frame.features.descriptors[new], kf.id)

    def _u_right(self, frame: StereoFrame) -> np.ndarray:
        """Right-image column of each keypoint with a close stereo match (NaN elsewhere)."""
        cam = self.camera
        z = frame.points_c[:, 2]
        close = np.isfinite(z) & (z < self.config.close_depth_baselines * cam.baseline)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(close, frame.features.xy[:, 0] - cam.fx * cam.baseline / z, np.nan)

    def _around(self) -> int | None:
        """The keyframe (number) the local map is centred on: None (the newest keyframes)
        unless localising in a map made before."""
        return self._ref_index if self.localisation_only else None

    def _update_reference(self, inliers: np.ndarray, around: int | None) -> None:
        """The reference keyframe after a pose in localisation mode: of the keyframes
        around the last reference (or the relocalisation's candidate), the one that
        observes most of the pose's inlier points (ORB-SLAM's reference keyframe)."""
        centre = around if around is not None else self._ref_index
        if centre is None:
            return
        kfs = self.map.keyframes
        w = self.config.local_window
        lo = max(0, min(centre - w // 2, len(kfs) - w))
        shared = [np.isin(kf.point_ids, inliers).sum() for kf in kfs[lo : lo + w]]
        self._ref_index = lo + int(np.argmax(shared))

    def _search(
        self, frame: StereoFrame, T_cw: np.ndarray, radius: float, around: int | None = None
    ):
        """Map point ids and the keypoint index each matched, by projection; and the ids
        of every local point predicted in view. The local map: the last ``local_window``
        keyframes, or those around keyframe number ``around`` (after relocalisation; in
        localisation mode, the reference keyframe)."""
        if around is None:
            around = self._around()
        ids = self.map.local_points(self.config.local_window, around)
        uv, z = project(T_cw, self.map.positions[ids], self.K)
        cam = self.camera
        ok = (
            (z > 0)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < cam.width)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < cam.height)
        )
        ids, uv = ids[ok], uv[ok]
        feats = frame.features
        none = np.zeros(0, np.int64)
        if len(ids) == 0 or len(feats) == 0:
            return none, none, ids
        reach = radius * feats.scale.astype(np.float64)
        pi, ki = pairs_within(uv, feats.xy.astype(np.float64), reach, float(reach.max()))
        if len(pi) == 0:
            return none, none, ids
        dist = row_distances(self.map.descriptors[ids[pi]], feats.descriptors[ki])
        cfg = self.config
        pi, ki = unique_best_matches(
            pi, ki, dist.astype(np.float64), feats.octave, len(feats), cfg.max_hamming,
            cfg.search_ratio,
        )  # fmt: skip
        return ids[pi], ki, ids

    def _pose(
        self, frame: StereoFrame, T_cw: np.ndarray, ids: np.ndarray, kp: np.ndarray
    ) -> PoseEstimate:
        sigma = frame.features.scale[kp].astype(np.float64)
        u_right = self._u_right(frame)[kp]  # all NaN for monocular frames
        bf = self.camera.fx * self.camera.baseline
        xy = frame.features.xy[kp]
        return optimise_pose(T_cw, self.map.positions[ids], xy, sigma, self.K, u_right, bf)
