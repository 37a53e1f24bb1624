"""Map points and keyframes, in arrays (ORB-SLAM's MapPoint / KeyFrame / Map), and the
culling rules of ORB-SLAM's LocalMapping."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class KeyFrame:
    """A frame kept for the map: pose (camera to world), its keypoints (``xy``, ``scale``,
    right-image column ``u_right``, NaN without stereo, ``descriptors``) and which map point
    each keypoint observes (−1: none)."""

    id: int
    frame: int
    timestamp: float
    T_wc: np.ndarray
    point_ids: np.ndarray
    xy: np.ndarray
    scale: np.ndarray
    u_right: np.ndarray
    descriptors: np.ndarray


@dataclass(frozen=True)
class RetiredKeyFrame:
    """What is left of a keyframe retired from a bounded map (:meth:`Map.retire`): which
    frame it was and where, without its keypoints or the points only it observed."""

    id: int
    frame: int
    timestamp: float
    T_wc: np.ndarray


@dataclass
class Map:
    """Map points as growing arrays: world position, a representative descriptor, the
    keyframe that created it, how often tracking predicted it in view (``visible``) and
    found it (``found``), and whether culling removed it (``bad``). Keyframe ids are never
    reused, so they stay valid after keyframes are culled. A bounded map
    (:meth:`retire`) keeps the newest keyframes and the points they observe; the older
    keyframes are listed in ``retired``, pose only, and point ids change when it compacts
    (:attr:`compactions` counts them)."""

    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    descriptors: np.ndarray = field(default_factory=lambda: np.zeros((0, 32), np.uint8))
    origin: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    visible: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    found: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    bad: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    keyframes: list[KeyFrame] = field(default_factory=list)
    next_keyframe_id: int = 0
    culled_points: int = 0
    culled_keyframes: int = 0
    retired: list[RetiredKeyFrame] = field(default_factory=list)
    compactions: int = 0
    _retired_since: int = field(default=0, repr=False)
    _buffers: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        """Map points in use (culled ones not counted)."""
        return int(len(self.positions) - self.bad.sum())

    def add_points(
        self, positions: np.ndarray, descriptors: np.ndarray, keyframe: int
    ) -> np.ndarray:
        """Append points; their new ids. Each array is a view of a buffer with room to
        spare, which doubles when full: appending costs the new points, not a copy of the
        whole map (with ~1.6 M points after a 30-minute flight, a copy of ~130 MB at every
        keyframe)."""
        start = len(self.positions)
        n = len(positions)
        if not len(self.descriptors):  # the first points set the kind of descriptor
            self.descriptors = np.zeros(
                (0, *np.shape(descriptors)[1:]), np.asarray(descriptors).dtype
            )
        self._append("positions", positions)
        self._append("descriptors", descriptors)
        self._append("origin", np.full(n, keyframe, np.int64))
        self._append("visible", np.ones(n, np.int64))
        self._append("found", np.ones(n, np.int64))
        self._append("bad", np.zeros(n, bool))
        return np.arange(start, start + n)

    def _append(self, name: str, rows: np.ndarray) -> None:
        """The array ``name`` with ``rows`` after it: written into the spare room of the
        buffer it is the head of, or into a new buffer of twice the size (the values are
        those ``np.concatenate`` gives; only the storage differs). An array that is not
        the head of this map's own buffer (one given to the constructor, or a deep copy's)
        is copied into a new buffer first, never written past."""
        array = getattr(self, name)
        rows = np.asarray(rows, dtype=array.dtype).reshape(-1, *array.shape[1:])
        start, end = len(array), len(array) + len(rows)
        buffer = self._buffers.get(name)
        if buffer is None or array.base is not buffer or len(buffer) < end:
            grown = np.empty((max(end, 2 * start, 256), *array.shape[1:]), array.dtype)
            grown[:start] = array
            self._buffers[name] = buffer = grown
        buffer[start:end] = rows
        setattr(self, name, buffer[:end])

    @property
    def keyframes_made(self) -> int:
        """Keyframes in the map and retired from it (culled ones not counted)."""
        return len(self.keyframes) + len(self.retired)

    def retire(self, keep: int) -> int:
        """Bound the map to its newest ``keep`` keyframes, as sliding-window odometry
        (OKVIS, VINS-Fusion) bounds its state: the older keyframes leave with their
        keypoints, descriptors and observations (a pose stays in ``retired``), and the
        points no kept keyframe observes leave the point arrays. Tracking, local BA and
        relocalisation read only kept keyframes and the points they observe, so with
        ``keep`` above the keyframes local BA reaches (window + fixed neighbours) the
        poses are those of the unbounded map unless relocalisation would have found an
        older keyframe. The arrays are compacted in place once a quarter of ``keep`` has
        left since the last compaction (a pass over the kept map, its cost shared by
        those keyframes), which renumbers the points; call it only when nothing else
        holds point ids (no local BA in flight). Returns the keyframes retired."""
        n = len(self.keyframes) - keep
        if n <= 0:
            return 0
        gone, self.keyframes = self.keyframes[:n], self.keyframes[n:]
        self.retired.extend(RetiredKeyFrame(k.id, k.frame, k.timestamp, k.T_wc) for k in gone)
        self._retired_since += n
        if self._retired_since >= max(1, keep // 4):
            self._compact()
        return n

    def _compact(self) -> None:
        """Drop the points that no kept keyframe observes and the culled ones, and
        renumber the rest in order (the kept keyframes' observations follow)."""
        observed = np.zeros(len(self.positions), bool)
        for kf in self.keyframes:
            observed[kf.point_ids[kf.point_ids >= 0]] = True
        keep = observed & ~self.bad
        new_id = np.where(keep, np.cumsum(keep) - 1, -1)
        for kf in self.keyframes:
            claimed = kf.point_ids >= 0
            kf.point_ids[claimed] = new_id[kf.point_ids[claimed]]
        for name in ("positions", "descriptors", "origin", "visible", "found", "bad"):
            array = getattr(self, name)
            rows = array[keep]
            buffer = self._buffers.get(name)
            if buffer is not None and array.base is buffer:  # in place: the room stays
                buffer[: len(rows)] = rows
                rows = buffer[: len(rows)]
            setattr(self, name, rows)
        self._retired_since = 0
        self.compactions += 1

    def local_points(self, window: int, around: int | None = None) -> np.ndarray:
        """Ids of the good points observed by the last ``window`` keyframes, or with
        ``around`` by the ``window`` keyframes nearest in order to keyframe number
        ``around`` (a relocalisation's candidate)."""
        if around is None:
            kfs = self.keyframes[-window:]
        else:
            lo = max(0, min(around - window // 2, len(self.keyframes) - window))
            kfs = self.keyframes[lo : lo + window]
        ids = [kf.point_ids[kf.point_ids >= 0] for kf in kfs]
        if not ids:
            return np.zeros(0, np.int64)
        ids = np.unique(np.concatenate(ids))
        return ids[~self.bad[ids]]

    def observations(self) -> np.ndarray:
        """For every point, the number of keyframes observing it."""
        ids = [kf.point_ids[kf.point_ids >= 0] for kf in self.keyframes]
        return np.bincount(np.concatenate(ids), minlength=len(self.positions))

    def cull_points(self, newest: int, min_observers: int, min_found_ratio: float = 0.25) -> int:
        """ORB-SLAM's MapPointCulling over the points created by the last three keyframes:
        a point tracking found in fewer than ``min_found_ratio`` of the frames that should
        have seen it, or one that two keyframes later is observed by fewer than
        ``min_observers`` keyframes, is removed (and its observations erased). Returns how
        many were removed."""
        age = newest - self.origin
        recent = (age <= 3) & ~self.bad
        ratio = self.found / np.maximum(self.visible, 1)
        observers = self.observations()
        cull = recent & ((ratio < min_found_ratio) | ((age >= 2) & (observers < min_observers)))
        if cull.any():
            self.bad |= cull
            for kf in self.keyframes:
                claimed = kf.point_ids >= 0
                kf.point_ids[claimed & cull[np.maximum(kf.point_ids, 0)]] = -1
        n = int(cull.sum())
        self.culled_points += n
        return n

    def cull_keyframes(self, window: int, protect: int, redundancy: float = 0.9) -> int:
        """ORB-SLAM's KeyFrameCulling inside the local window: a keyframe (not the map's
        first, not among the window's ``protect`` oldest, not the newest) whose points are
        observed by at least three other keyframes for ≥ ``redundancy`` of them adds
        nothing and is removed. Returns how many were removed."""
        removed = 0
        first_id = self.keyframes[0].id if self.keyframes else -1
        candidates = self.keyframes[-window:][protect:-1]
        for kf in candidates:
            if kf.id == first_id:
                continue
            pids = kf.point_ids[kf.point_ids >= 0]
            pids = pids[~self.bad[pids]]
            if len(pids) == 0:
                continue
            others = self.observations()[pids] - 1
            if np.mean(others >= 3) >= redundancy:
                self.keyframes.remove(kf)
                removed += 1
        self.culled_keyframes += removed
        return removed
