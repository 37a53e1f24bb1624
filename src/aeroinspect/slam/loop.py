"""Loop closure for the stereo and monocular trackers (ORB-SLAM's LoopClosing thread), off
the tracking path.

1. **Detection**, on the loop thread, for every keyframe: its bag of words
   (:mod:`aeroinspect.slam.places`) is scored against every earlier keyframe. A
   keyframe connected to it (one whose points it observes, or one of the last
   ``local_window``) is never a candidate, and the lowest score among the connected
   ones is the bar a candidate must pass (ORB-SLAM's ``minScore``: what "looks alike"
   means in this place). Candidates are pooled into groups (a keyframe and its
   ``group`` neighbours each side), a group's score is the sum of its members'; groups
   within 75 % of the best are kept, and a group must be found again by
   ``consistency`` consecutive keyframes (their groups overlapping) before its best
   keyframe is returned as a loop candidate.
2. **Geometric check**, on the loop thread, for the first frame tracked after the
   detection is due, against a copy of the candidate's neighbourhood taken then
   (:func:`submap`): the frame is matched to the points of the candidate and its
   neighbours (ratio test), PnP-RANSAC and the pose optimisation give its pose in the
   map, and the candidate's local map searched by projection must confirm it with
   ``min_inliers`` inliers (and tracking's guards on the share of inliers and of strong
   matches). The loop's pose must then agree with the odometry's within its drift
   (``LoopConfig.drift``).
3. **Pose graph**, on the loop thread: every keyframe a node (GTSAM ``Pose3``), edges
   between consecutive keyframes, between a keyframe and the recent ones whose points
   it tracked (ORB-SLAM's essential graph), every loop found so far, and the new one,
   from the newest keyframe to the candidate; the first keyframe fixed.
   Levenberg–Marquardt.
4. **Correction**, on the tracking thread, ``delay`` frames after the check was handed
   over and with no local BA in flight (whose result, computed before the loop, would
   undo it): every keyframe moves by its correction ``C_k = T'_k · T_k⁻¹`` (applied to
   its current pose, so a local BA applied meanwhile is carried along; the rotation
   kept a rotation, :func:`~aeroinspect.slam.geometry.rigid`), every point by its
   creating keyframe's, keyframes and points made since by the newest keyframe's, as do
   the tracker's pose and velocity. Then the points the frame matched in the old map
   are fused: each new point the frame tracked at the same keypoint is replaced by the
   old one in every keyframe, so tracking goes on in the old map (and local BA holds
   the old keyframes that made them fixed, ``window_problem(origins=True)``).

A monocular map drifts in scale too, so its loop is a similarity (ORB-SLAM's Sim(3)): the
scale between the maps is the median ratio of the depths, along the same keypoint's ray,
of the point the frame tracked and the old point the check matched there
(:meth:`LoopCloser._scale`); the graph's nodes are GTSAM ``Similarity3``
(:func:`sim3_pose_graph`); every correction is a similarity, which scales the points,
the tracker's velocity and the keyframes' units (``StereoTracker.keyframe_scale``); and
the drift guard allows ``LoopConfig.mono_drift``.

Every result is applied at a fixed frame (waiting for the thread only if it is not done
by then), so a run is reproducible whatever the machine's load, as local mapping's is
(:mod:`aeroinspect.slam.mapping`). :attr:`LoopCloser.closures` lists the loops closed;
the odometry counts them in its reset counter (the pose jumps).
"""

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import faiss
import gtsam
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from aeroinspect.features.frame import StereoFrame
from aeroinspect.slam.geometry import invert, rigid
from aeroinspect.slam.map import Map
from aeroinspect.slam.places import PlaceDatabase, Vocabulary, builtin_vocabulary


@dataclass(frozen=True)
class LoopConfig:
    """``vocabulary``: a vocabulary file (None: the shipped one for the descriptors);
    ``consistency``: consecutive keyframes that must find the same place; ``group``:
    neighbours each side pooled with a candidate; ``min_inliers``: of the geometric
    check; ``gap``: keyframes after a closure before the next detection counts;
    ``ransac_iterations``: the check's PnP-RANSAC's (ORB-SLAM's Sim(3) RANSAC's 300; a
    candidate that fails costs all of them);
    ``delay``: frames from handing work to the loop thread to applying its result;
    ``rotation_sigma`` (rad) and ``translation_sigma`` (m): every pose-graph edge's, and
    ``scale_sigma`` (of the log scale) a monocular graph's; ``min_scale_pairs``: points a
    monocular loop's frame tracked in both maps, whose depths give the scale between them.
    ``drift`` (share of the distance flown), ``drift_floor`` (m), ``rotation_drift``
    (deg/m) and ``rotation_floor`` (deg): the odometry's drift the loop must agree with.
    Between the candidate and the newest keyframe the graph holds a path of length ``s``
    (along the odometry, or shorter through loops closed before); a loop whose pose
    differs from the odometry's by more than 3σ, σ = floor + rate · s, is refused. This
    is the aliasing guard of a vessel whose plates and seams repeat: on the loop mission
    the view down the axis from 3.1 m "matched" the first keyframe with 172 inliers and a
    pose 3.3 m off. The default rate is six times the odometry's drift there (6.7 cm in
    40 m without closure). A monocular map's positions drift with its scale, so its rate is
    ``mono_drift`` (six times the 1.8 % a lap of that mission drifted monocular, 18 cm
    Sim(3) ATE in 10 m; the map's units are near metres, its first median depth 1)."""

    vocabulary: Path | None = None
    consistency: int = 3
    group: int = 2
    min_inliers: int = 50
    gap: int = 10
    ransac_iterations: int = 300
    delay: int = 2
    rotation_sigma: float = 0.01
    translation_sigma: float = 0.01
    scale_sigma: float = 0.01
    min_scale_pairs: int = 10
    drift: float = 0.01
    mono_drift: float = 0.1
    drift_floor: float = 0.02
    rotation_drift: float = 1.0
    rotation_floor: float = 1.0


@dataclass
class _Detection:
    keyframe: int
    due: int
    future: Future


@dataclass
class _Check:
    """A loop candidate's geometric check and pose graph, made on the loop thread from
    copies taken on the tracking thread (nothing the tracker changes meanwhile)."""

    frame: StereoFrame
    key: int  # the keyframe that found the candidate
    candidate: int
    submap: Map  # the candidate's neighbourhood, points renumbered
    point_ids: np.ndarray  # the submap's points' ids in the map
    at: int  # the candidate's index in the submap's keyframes
    T_cw: np.ndarray  # the frame's pose by the odometry
    tracked: dict[int, int]  # keypoint → map point id, the frame's tracked inliers
    ids: list[int]  # the graph's nodes (keyframe ids, increasing)
    poses: np.ndarray  # (K, 4, 4) T_wc of the nodes
    pairs: list[tuple[int, int]]  # odometry and covisibility edges (node indices)
    loops: list[tuple[int, int, np.ndarray]]  # the loops closed before (keyframe ids)
    newest_frame: int  # the frame the newest keyframe was made at
    compactions: int
    mono: bool = False  # a monocular map: Sim(3), the scale found from the points
    tracked_xyz: dict[int, np.ndarray] = field(default_factory=dict)  # keypoint → its point


@dataclass
class _Verdict:
    """What the check gave: the loop edge, the optimised poses, the points to fuse and
    the record; or why the candidate was refused."""

    why: str | None = None
    edge: tuple[int, int, np.ndarray] | None = None
    optimised: np.ndarray | None = None
    fusion: list[tuple[int, int]] = field(default_factory=list)
    record: "Closure | None" = None
    check: _Check | None = None


@dataclass
class Closure:
    """A loop closed: at ``frame``, keyframe ``keyframe`` (the newest, made at frame
    ``keyframe_frame``) to ``candidate`` (made at ``candidate_frame``), with the
    geometric check's ``inliers`` and the candidate's pose in the newest keyframe's
    frame as the loop measured it (``edge``, 4×4 as lists); the pose graph moved the
    newest keyframe by ``translation`` m and ``rotation`` deg; ``fused`` points merged
    into the old map; ``scale``: old map units per new one at the loop (1 for stereo;
    monocular maps drift in scale)."""

    frame: int
    keyframe: int
    keyframe_frame: int
    candidate: int
    candidate_frame: int
    inliers: int
    edge: list = field(default_factory=list)
    translation: float = 0.0
    rotation: float = 0.0
    fused: int = 0
    scale: float = 1.0


@dataclass
class _Detector:
    """The detection state, touched only by the loop thread."""

    database: PlaceDatabase
    config: LoopConfig
    groups: list[tuple[frozenset[int], int]] = field(default_factory=list)

    def detect(
        self, key: int, descriptors: np.ndarray, connected: frozenset[int], quiet_until: int
    ) -> int | None:
        """The loop candidate keyframe ``key`` finds (None: none yet); nothing before
        keyframe ``quiet_until`` (a closure's gap)."""
        row = self.database.vocabulary.bow(descriptors)
        try:
            return self._candidate(key, row, connected, quiet_until)
        finally:
            self.database.add(key, row)

    def _candidate(
        self, key: int, row: np.ndarray, connected: frozenset[int], quiet_until: int
    ) -> int | None:
        keys, scores = self.database.scores(row)
        near = np.isin(keys, list(connected))
        if not near.any() or key < quiet_until:
            self.groups = []
            return None
        bar = float(scores[near].min())
        ok = ~near & (scores >= bar) & (scores > 0)
        if not ok.any():
            self.groups = []
            return None
        g = self.config.group
        s_ok = np.where(ok, scores, 0.0)
        lo = np.searchsorted(keys, keys - g)  # each keyframe's group: ids within ±g
        hi = np.searchsorted(keys, keys + g, side="right")
        total = np.concatenate([[0.0], np.cumsum(s_ok)])
        pooled = total[hi] - total[lo]
        top = float(pooled[ok].max())
        kept = {}
        for i in np.flatnonzero(ok & (pooled >= 0.75 * top)):
            members = np.arange(lo[i], hi[i])
            members = members[ok[members]]
            best = int(keys[members[np.argmax(scores[members])]])
            kept.setdefault(best, frozenset(keys[members].tolist()))
        groups, found = [], None
        for best, members in kept.items():
            count = 1 + max((c for m, c in self.groups if m & members), default=0)
            groups.append((members, count))
            if count >= self.config.consistency and found is None:
                found = best
        self.groups = [] if found is not None else groups
        return found


def pose_graph(
    poses: np.ndarray,
    edges: list[tuple[int, int, np.ndarray]],
    rotation_sigma: float,
    translation_sigma: float,
    fixed: int = 0,
) -> np.ndarray:
    """Optimise the poses ``(K, 4, 4)`` (camera to world) over relative-pose edges
    ``(a, b, T_ab)`` (T_ab = T_a⁻¹ · T_b as measured), node ``fixed`` held; the new
    poses."""
    graph = gtsam.NonlinearFactorGraph()
    sigmas = np.array([rotation_sigma] * 3 + [translation_sigma] * 3)
    noise = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
    values = gtsam.Values()
    for i, T in enumerate(poses):
        values.insert(i, gtsam.Pose3(rigid(T)))
    graph.add(
        gtsam.PriorFactorPose3(
            fixed, gtsam.Pose3(poses[fixed]), gtsam.noiseModel.Diagonal.Sigmas(sigmas * 1e-3)
        )
    )
    for a, b, T_ab in edges:
        graph.add(gtsam.BetweenFactorPose3(a, b, gtsam.Pose3(T_ab), noise))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(50)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return np.array([result.atPose3(i).matrix() for i in range(len(poses))])


def scale_of(W: np.ndarray) -> float:
    """The scale of a similarity ``W`` (4×4, ``x → sRx + t``)."""
    return float(np.cbrt(np.linalg.det(W[:3, :3])))


def spent(E: np.ndarray) -> np.ndarray:
    """A monocular loop's edge once its correction is applied: ``E = S_n⁻¹ · S_m`` took
    the candidate's camera into the newest keyframe's units (scale 1/s); after the
    correction both keyframes are in the old map's units, and the edge is their rigid
    relative pose there. Kept as measured, every later graph would apply the scale jump
    again (two laps monocular: 1.41 cm final ATE with this, 122 cm without)."""
    out = np.array(E, np.float64, copy=True)
    out[:3, :] /= scale_of(E)
    return out


def _to_sim3(W: np.ndarray) -> "gtsam.Similarity3":
    s = scale_of(W)
    return gtsam.Similarity3(gtsam.Rot3(rigid(W)[:3, :3]), W[:3, 3] / s, s)


def _from_sim3(S: "gtsam.Similarity3") -> np.ndarray:
    m = S.matrix()  # GTSAM's [R t/s; 0 1/s], the same map as [sR t; 0 1]
    return m / m[3, 3]


def sim3_pose_graph(
    poses: np.ndarray,
    edges: list[tuple[int, int, np.ndarray]],
    rotation_sigma: float,
    translation_sigma: float,
    scale_sigma: float,
    fixed: int = 0,
) -> np.ndarray:
    """:func:`pose_graph` in Sim(3) (ORB-SLAM's monocular essential graph): the poses are
    similarities ``(K, 4, 4)`` (camera to world, ``x → sRx + t``; odometry's with s = 1),
    each edge ``(a, b, S_ab)`` a measured ``S_a⁻¹ · S_b`` (GTSAM ``Similarity3``); the
    new poses, each with the scale that takes its camera's units into the fixed node's."""
    graph = gtsam.NonlinearFactorGraph()
    sigmas = np.array([rotation_sigma] * 3 + [translation_sigma] * 3 + [scale_sigma])
    noise = gtsam.noiseModel.Diagonal.Sigmas(sigmas)
    values = gtsam.Values()
    for i, W in enumerate(poses):
        values.insert(i, _to_sim3(W))
    graph.add(
        gtsam.PriorFactorSimilarity3(
            fixed, _to_sim3(poses[fixed]), gtsam.noiseModel.Diagonal.Sigmas(sigmas * 1e-3)
        )
    )
    for a, b, S_ab in edges:
        graph.add(gtsam.BetweenFactorSimilarity3(a, b, _to_sim3(S_ab), noise))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(50)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return np.array([_from_sim3(result.atSimilarity3(i)) for i in range(len(poses))])


def _fusion(c: _Check, found) -> list[tuple[int, int]]:
    """(new point id, old point id): where the frame tracked a new point at a keypoint
    the check matched to an old one (each old point once)."""
    inl = found.estimate.inlier
    old_of = dict(zip(found.kp[inl].tolist(), c.point_ids[found.ids[inl]].tolist(), strict=True))
    pairs, taken = [], set()
    for j, n_id in c.tracked.items():
        o_id = old_of.get(j)
        if o_id is not None and o_id != n_id and o_id not in taken:
            pairs.append((n_id, o_id))
            taken.add(o_id)
    return pairs


def _angle(R: np.ndarray) -> float:
    """The rotation angle of ``R`` (deg)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def submap(world: Map, k: int, window: int, group: int) -> tuple[Map, np.ndarray, int]:
    """A copy of the neighbourhood of keyframe number ``k``: the ``window`` keyframes
    around it and its ``group`` neighbours each side, with the good points they observe
    renumbered; the points' ids in ``world`` and ``k``'s index in the copy."""
    kfs = world.keyframes
    lo = max(0, min(k - window // 2, len(kfs) - window))
    first, last = min(lo, k - group), max(lo + window, k + group + 1)
    chosen = kfs[max(0, first) : last]
    seen = np.concatenate([kf.point_ids[kf.point_ids >= 0] for kf in chosen])
    ids = np.unique(seen)
    ids = ids[~world.bad[ids]]
    lookup = np.full(len(world.positions), -1, np.int64)
    lookup[ids] = np.arange(len(ids))
    sub = Map()
    sub.positions = world.positions[ids].copy()
    sub.descriptors = world.descriptors[ids].copy()
    sub.origin = world.origin[ids].copy()
    sub.visible = np.zeros(len(ids), np.int64)
    sub.found = np.zeros(len(ids), np.int64)
    sub.bad = np.zeros(len(ids), bool)

    def renumbered(kf):
        pids = np.where(kf.point_ids >= 0, lookup[np.maximum(kf.point_ids, 0)], -1)
        return replace(kf, point_ids=pids, T_wc=kf.T_wc.copy())

    sub.keyframes = [renumbered(kf) for kf in chosen]
    return sub, ids, k - max(0, first)


class LoopCloser:
    """Loop detection and correction for one map (see the module's docstring); the
    tracker calls :meth:`keyframe`, :meth:`before_frame` and :meth:`after_pose`.
    :attr:`closures` lists the loops closed, :attr:`rejected` the candidates the checks
    refused and why."""

    def __init__(self, config: LoopConfig, descriptor_kind: str, camera, tracker_config) -> None:
        self.config = config
        self._camera = camera
        vocab = (
            builtin_vocabulary(descriptor_kind)
            if config.vocabulary is None
            else Vocabulary.load(config.vocabulary)
        )
        faiss.omp_set_num_threads(1)  # the words are looked up beside tracking
        self._detector = _Detector(PlaceDatabase(vocab), config)
        self._tracking = replace(tracker_config, loop_closure=False)  # the checker's
        self._window = tracker_config.local_window
        self._reach = tracker_config.local_window + tracker_config.ba_fixed_neighbours
        self._pool: ThreadPoolExecutor | None = None
        self._detections: list[_Detection] = []
        self._check: tuple[int, Future] | None = None  # (due frame, verdict)
        self._covisible: set[tuple[int, int]] = set()  # keyframe id pairs
        self._quiet_until = -1  # keyframe id before which no detection counts (a closure)
        self.edges: list[tuple[int, int, np.ndarray]] = []  # loops closed (keyframe ids)
        self.closures: list[Closure] = []
        self.rejected: list[str] = []
        self._fused = np.zeros(0, np.int64)  # old point ids fused in (sorted)
        self._fused_at = 0  # the map's compactions then (ids change at one)

    def _submit(self, fn, *args) -> Future:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="loop-closing")
        return self._pool.submit(fn, *args)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    @property
    def busy(self) -> bool:
        return self._check is not None

    def fused_points(self, world: Map) -> np.ndarray:
        """The ids of the old points fused in by closures (sorted; none once a bounded
        map has renumbered its points since)."""
        if world.compactions != self._fused_at:
            self._fused, self._fused_at = np.zeros(0, np.int64), world.compactions
        return self._fused

    def keyframe(self, world: Map, frame_count: int) -> None:
        """A keyframe was inserted (the map's newest): detect on the loop thread."""
        kf = world.keyframes[-1]
        seen = kf.point_ids[kf.point_ids >= 0]
        origins, counts = np.unique(world.origin[seen], return_counts=True)
        # essential-graph edges: to the recent keyframes whose points it tracked (not to
        # old ones whose points a closure fused in: their relative pose is the drifted
        # one, which the loop's edge measures instead)
        recent = {k.id for k in world.keyframes[-self._reach - 1 : -1]}
        for o, c in zip(origins.tolist(), counts.tolist(), strict=True):
            if o in recent and c >= 15:
                self._covisible.add((o, kf.id))
        connected = set(origins.tolist())
        connected.update(k.id for k in world.keyframes[-self._window - 1 :])
        future = self._submit(
            self._detector.detect, kf.id, kf.descriptors, frozenset(connected), self._quiet_until
        )
        self._detections.append(_Detection(kf.id, frame_count + self.config.delay, future))

    def after_pose(self, tracker, frame: StereoFrame, ids: np.ndarray, kp: np.ndarray) -> None:
        """After ``frame`` was tracked (its inlier matches ``ids`` ↔ keypoints ``kp``):
        collect the detections due; hand the first candidate's check to the loop thread
        (one at a time)."""
        now = tracker._frames
        due = [d for d in self._detections if d.due <= now]
        self._detections = [d for d in self._detections if d.due > now]
        for d in due:
            candidate = d.future.result()  # waits if not done
            if candidate is None or self._check is not None:
                continue
            check = self._copies(tracker, frame, ids, kp, d.keyframe, candidate)
            if check is not None:
                self._check = (now + self.config.delay, self._submit(self._verify, check))

    def _copies(self, tracker, frame, ids, kp, key: int, candidate: int) -> _Check | None:
        world: Map = tracker.map
        index = {kf.id: i for i, kf in enumerate(world.keyframes)}
        if candidate not in index or key not in index:
            return None
        sub, point_ids, at = submap(world, index[candidate], self._window, self.config.group)
        nodes = sorted(
            [(r.id, r.T_wc) for r in world.retired] + [(k.id, k.T_wc) for k in world.keyframes]
        )
        node_ids = [i for i, _ in nodes]
        where = {i: n for n, i in enumerate(node_ids)}
        pairs = {(n, n + 1) for n in range(len(node_ids) - 1)}
        pairs |= {(where[a], where[b]) for a, b in self._covisible if a in where and b in where}
        xyz = dict(zip(kp.tolist(), world.positions[ids], strict=True)) if tracker.mono else {}
        return _Check(
            frame, key, candidate, sub, point_ids, at, tracker._T_cw.copy(),
            dict(zip(kp.tolist(), ids.tolist(), strict=True)), node_ids,
            np.array([T for _, T in nodes]), sorted(pairs), list(self.edges),
            world.keyframes[-1].frame, world.compactions, tracker.mono, xyz,
        )  # fmt: skip

    # -- on the loop thread --------------------------------------------------------------

    def _verify(self, c: _Check) -> _Verdict:
        """The geometric check, the drift guard, then the pose graph (monocular: the
        scale between the maps from the points the frame sees in both, then Sim(3))."""
        name = f"keyframe {c.key} → {c.candidate}"
        found = self._located(c)
        if isinstance(found, str):
            return _Verdict(f"{name}: {found}")
        scale = 1.0
        if c.mono:
            scale = self._scale(c, found)
            if isinstance(scale, str):
                return _Verdict(f"{name}: {scale}")
        # the newest keyframe as the loop puts it (its pose relative to the frame kept,
        # its translation in the old map's units)
        newest = len(c.ids) - 1
        T_frame_kf = c.T_cw @ c.poses[newest]
        T_frame_kf[:3, 3] *= scale
        T_wc_loop = invert(found.estimate.T_cw) @ T_frame_kf
        old = c.ids.index(c.candidate)
        why = self._disagreement(c, old, T_wc_loop)
        if why is not None:
            return _Verdict(f"{name}: {why}")
        cfg = self.config
        if c.mono:  # the similarity taking the newest keyframe's own units into the old map
            S_loop = T_wc_loop.copy()
            S_loop[:3, :3] *= scale
            edge = (c.ids[newest], c.candidate, np.linalg.inv(S_loop) @ c.poses[old])
        else:
            edge = (c.ids[newest], c.candidate, invert(T_wc_loop) @ c.poses[old])
        where = {i: n for n, i in enumerate(c.ids)}
        edges = [(a, b, invert(c.poses[a]) @ c.poses[b]) for a, b in c.pairs]
        edges += [
            (where[a], where[b], T) for a, b, T in [*c.loops, edge] if a in where and b in where
        ]
        if c.mono:
            optimised = sim3_pose_graph(c.poses, edges, cfg.rotation_sigma,
                                        cfg.translation_sigma, cfg.scale_sigma)  # fmt: skip
        else:
            optimised = pose_graph(c.poses, edges, cfg.rotation_sigma, cfg.translation_sigma)
        record = Closure(
            c.frame.index, c.ids[newest], c.newest_frame, c.candidate,
            c.submap.keyframes[c.at].frame, found.estimate.inliers, edge[2].tolist(),
            scale=scale,
        )  # fmt: skip
        return _Verdict(None, edge, optimised, _fusion(c, found), record, c)

    def _scale(self, c: _Check, found) -> float | str:
        """Old map units per new one (monocular): the median ratio of the depths of the
        points the frame tracked and the old points the check matched at the same
        keypoints (the same ray: its two depths), each in its own map's pose of the
        frame; why not, with fewer than ``min_scale_pairs`` of them."""
        inl = found.estimate.inlier
        T_loop, ratios = found.estimate.T_cw, []
        for j, o in zip(found.kp[inl].tolist(), found.ids[inl].tolist(), strict=True):
            x_new = c.tracked_xyz.get(j)
            if x_new is None:
                continue
            d_new = np.linalg.norm(c.T_cw[:3, :3] @ x_new + c.T_cw[:3, 3])
            d_old = np.linalg.norm(T_loop[:3, :3] @ c.submap.positions[o] + T_loop[:3, 3])
            if d_new > 0:
                ratios.append(d_old / d_new)
        if len(ratios) < self.config.min_scale_pairs:
            return (
                f"{len(ratios)} points seen in both maps < {self.config.min_scale_pairs}: no scale"
            )
        return float(np.median(ratios))

    def _located(self, c: _Check):
        """The frame's pose in the candidate's neighbourhood (PnP-RANSAC, the local map,
        tracking's guards, ``min_inliers``) by a tracker of the copy; why not."""
        from aeroinspect.slam.tracking import StereoTracker

        cfg = self.config
        checker = StereoTracker(self._camera, self._tracking)
        checker.map = c.submap
        near = c.submap.keyframes[max(0, c.at - cfg.group) : c.at + cfg.group + 1]
        found = checker._against_keyframes(c.frame, near, 0.75, cfg.ransac_iterations)
        if isinstance(found, str):
            return found
        found = checker._local_refine(c.frame, found, "loop", around=c.at)
        why = checker._refusal(c.frame, found, 0.0)
        n = found.estimate.inliers
        if why is None and n < cfg.min_inliers:
            why = f"{n} inliers < {cfg.min_inliers}"
        return found if why is None else why

    def _disagreement(self, c: _Check, old: int, T_wc_loop: np.ndarray) -> str | None:
        """Why the loop's pose of the newest keyframe disagrees with the odometry's
        beyond its drift (None: it agrees). The drift grows with the path between the
        candidate and the newest keyframe through the graph: along the odometry, or
        through loops closed before."""
        newest = len(c.ids) - 1
        a, b = np.array([p for p in c.pairs]).T if c.pairs else (np.zeros(0, int),) * 2
        length = np.linalg.norm(c.poses[a, :3, 3] - c.poses[b, :3, 3], axis=1)
        where = {i: n for n, i in enumerate(c.ids)}
        loops = [(where[x], where[y]) for x, y, _ in c.loops if x in where and y in where]
        if loops:
            la, lb = np.array(loops).T
            a, b = np.concatenate([a, la]), np.concatenate([b, lb])
            length = np.concatenate([length, np.full(len(loops), 1e-9)])
        graph = csr_matrix((length + 1e-12, (a, b)), shape=(len(c.ids),) * 2)
        path = float(dijkstra(graph, directed=False, indices=old)[newest])
        D = invert(c.poses[newest]) @ T_wc_loop
        moved, turned = float(np.linalg.norm(D[:3, 3])), _angle(D[:3, :3])
        cfg = self.config
        t_max = 3 * (cfg.drift_floor + (cfg.mono_drift if c.mono else cfg.drift) * path)
        r_max = 3 * (cfg.rotation_floor + cfg.rotation_drift * path)
        if moved > t_max or turned > r_max:
            return (
                f"the loop moves the pose {moved:.2f} m, {turned:.1f}° after {path:.1f} m"
                f" of odometry (its drift allows {t_max:.2f} m, {r_max:.1f}°)"
            )
        return None

    # -- back on the tracking thread ----------------------------------------------------

    def finish(self, tracker) -> None:
        """Apply the check under way now (the end of a sequence; local BA done)."""
        if self._check is not None:
            self._check = (tracker._frames, self._check[1])
            self.before_frame(tracker)

    def before_frame(self, tracker) -> None:
        """At the start of a frame: apply the check due (when no local BA is in flight)."""
        if self._check is None or tracker._frames < self._check[0] or tracker.mapper.busy:
            return
        verdict: _Verdict = self._check[1].result()
        self._check = None
        if verdict.why is not None:
            self.rejected.append(verdict.why)
            return
        self._apply(tracker, verdict)

    def _apply(self, tracker, v: _Verdict) -> None:
        world: Map = tracker.map
        c_ids = v.check.ids
        corrections = {
            i: T_new @ np.linalg.inv(T_old)
            for i, T_new, T_old in zip(c_ids, v.optimised, v.check.poses, strict=True)
        }
        newest = corrections[c_ids[-1]]
        if v.check.mono:  # each keyframe's units, scaled as its correction scales them
            scales = tracker.keyframe_scale
            for kf_id in [*(r.id for r in world.retired), *(k.id for k in world.keyframes)]:
                s = scale_of(corrections.get(kf_id, newest))
                scales[kf_id] = scales.get(kf_id, 1.0) * s
        for kf in world.keyframes:
            kf.T_wc = rigid(corrections.get(kf.id, newest) @ kf.T_wc)
        world.retired = [
            replace(r, T_wc=rigid(corrections.get(r.id, newest) @ r.T_wc)) for r in world.retired
        ]
        if len(world.positions):
            keys = np.array(c_ids)
            stack = np.array([corrections[i] for i in c_ids] + [newest])
            slot = np.searchsorted(keys, world.origin)
            known = slot < len(keys)
            known[known] = keys[slot[known]] == world.origin[known]
            C = stack[np.where(known, slot, len(keys))]
            world.positions[:] = (
                np.einsum("nij,nj->ni", C[:, :3, :3], world.positions) + C[:, :3, 3]
            )
        tracker._correct(newest)
        tracker._T_cw = rigid(tracker._T_cw)
        a, b, E = v.edge
        self.edges.append((a, b, spent(E) if v.check.mono else E))
        record = v.record
        record.translation = float(np.linalg.norm(newest[:3, 3]))
        record.rotation = _angle(rigid(newest)[:3, :3])
        if world.compactions == v.check.compactions:
            record.fused = self._fuse(world, v.fusion)
            old = np.array([o for _, o in v.fusion], np.int64)
            self._fused = np.union1d(self.fused_points(world), old[~world.bad[old]])
        self.closures.append(record)
        self._quiet_until = world.next_keyframe_id + self.config.gap

    @staticmethod
    def _fuse(world: Map, fusion: list[tuple[int, int]]) -> int:
        """Replace each new point by the old one it is (in every keyframe)."""
        pairs = [(n, o) for n, o in fusion if not world.bad[n] and not world.bad[o]]
        if not pairs:
            return 0
        new, old = np.array(pairs).T
        lookup = np.arange(len(world.positions))
        lookup[new] = old
        first = int(world.origin[new].min())  # no keyframe before it observes a new point
        for kf in world.keyframes:
            if kf.id < first:
                continue
            seen = kf.point_ids >= 0
            kf.point_ids[seen] = lookup[kf.point_ids[seen]]
        world.bad[new] = True
        return len(pairs)
