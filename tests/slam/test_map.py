"""Map-point and keyframe culling (ORB-SLAM's LocalMapping rules)."""

import numpy as np

from aeroinspect.slam.map import KeyFrame, Map


def keyframe(kid: int, point_ids: list[int]) -> KeyFrame:
    n = len(point_ids)
    return KeyFrame(
        kid,
        kid,
        0.1 * kid,
        np.eye(4),
        np.array(point_ids, np.int64),
        np.zeros((n, 2)),
        np.ones(n),
        np.full(n, np.nan),
        np.zeros((n, 32), np.uint8),
    )


def test_points_found_too_rarely_or_seen_too_little_are_culled() -> None:
    world = Map()
    world.add_points(np.zeros((4, 3)), np.zeros((4, 32), np.uint8), 0)
    world.origin[:] = [0, 0, 1, 1]  # points 0, 1 from keyframe 0; 2, 3 from keyframe 1
    world.visible[:] = [10, 10, 10, 10]
    world.found[:] = [9, 9, 2, 9]  # point 2 found in 20 % of the frames that predicted it
    world.keyframes = [keyframe(0, [0, 1]), keyframe(1, [0, 2, 3]), keyframe(2, [0, 3])]
    # newest keyframe 2: point 1 is two keyframes old and seen by one keyframe → culled;
    # point 0 is seen by three; point 3 is one keyframe old (not judged on observers yet)
    assert world.cull_points(newest=2, min_observers=2) == 2
    assert world.bad.tolist() == [False, True, True, False]
    assert world.keyframes[0].point_ids.tolist() == [0, -1]  # observations erased
    assert world.keyframes[1].point_ids.tolist() == [0, -1, 3]
    assert len(world) == 2 and world.culled_points == 2
    assert world.local_points(5).tolist() == [0, 3]


def test_old_points_are_no_longer_judged() -> None:
    world = Map()
    world.add_points(np.zeros((1, 3)), np.zeros((1, 32), np.uint8), 0)
    world.visible[:], world.found[:] = 10, 1
    world.keyframes = [keyframe(0, [0])]
    assert world.cull_points(newest=4, min_observers=2) == 0  # created four keyframes ago


def test_a_redundant_keyframe_is_culled_and_the_protected_ones_kept() -> None:
    world = Map()
    world.add_points(np.zeros((10, 3)), np.zeros((10, 32), np.uint8), 0)
    every = list(range(10))
    world.keyframes = [keyframe(k, every) for k in range(5)]
    # window of 5, the oldest protected, the newest never culled: 1, 2, 3 are candidates;
    # each point is seen by four other keyframes, so 1 goes, then 2 (seen by three others)
    assert world.cull_keyframes(window=5, protect=1) == 2
    assert [kf.id for kf in world.keyframes] == [0, 3, 4]
    assert world.culled_keyframes == 2


def test_a_keyframe_with_its_own_points_is_kept() -> None:
    world = Map()
    world.add_points(np.zeros((12, 3)), np.zeros((12, 32), np.uint8), 0)
    shared = list(range(10))
    world.keyframes = [keyframe(0, shared), keyframe(1, [*shared[:8], 10, 11])]
    world.keyframes += [keyframe(k, shared) for k in (2, 3, 4)]
    # keyframe 1: 8 of its 10 points are seen by ≥ 3 others (80 % < 90 %) → kept
    world.cull_keyframes(window=5, protect=1)
    assert 1 in [kf.id for kf in world.keyframes]


def test_appending_points_gives_the_concatenation_without_copying_the_map() -> None:
    """Points added in 300 batches: the arrays equal the concatenation of the batches; an
    edit in place (a BA update) survives later appends; the buffer behind the arrays was
    reallocated only as it doubled (not once a batch); a deep copy owns its storage."""
    import copy

    rng = np.random.default_rng(0)
    m = Map()
    batches = [(rng.random((50, 3)), rng.integers(0, 255, (50, 32), dtype=np.uint8))
               for _ in range(300)]  # fmt: skip
    buffers = set()
    for k, (xyz, desc) in enumerate(batches):
        ids = m.add_points(xyz, desc, k)
        assert list(ids) == list(range(50 * k, 50 * k + 50))
        if k == 10:
            m.positions[3] = (7.0, 8.0, 9.0)  # as local BA writes its result
        buffers.add(id(m.positions.base))
    expected = np.concatenate([xyz for xyz, _ in batches])
    expected[3] = (7.0, 8.0, 9.0)
    np.testing.assert_array_equal(m.positions, expected)
    np.testing.assert_array_equal(m.descriptors, np.concatenate([d for _, d in batches]))
    np.testing.assert_array_equal(m.origin, np.repeat(np.arange(300), 50))
    assert m.positions.dtype == np.float64 and m.descriptors.dtype == np.uint8
    assert len(m) == 15000 and not m.bad.any() and len(buffers) <= 8  # 256 → 16384 rows
    twin = copy.deepcopy(m)
    twin.add_points(np.zeros((1, 3)), np.zeros((1, 32), np.uint8), 300)
    twin.positions[0] = -1.0
    assert len(m.positions) == 15000 and m.positions[0, 0] != -1.0  # the original untouched


def test_a_bounded_map_retires_old_keyframes_and_the_points_only_they_observe() -> None:
    world = Map()
    positions = np.arange(18, dtype=float).reshape(6, 3)
    descriptors = np.arange(6, dtype=np.uint8)[:, None].repeat(32, 1)
    world.add_points(positions, descriptors, 0)
    world.found[:] = [1, 2, 3, 4, 5, 6]
    world.bad[5] = True  # culled: goes at the next compaction whatever observes it
    world.keyframes = [
        keyframe(0, [0, 1, -1]),
        keyframe(1, [1, 2]),
        keyframe(2, [2, 3, -1]),
        keyframe(3, [3, 4]),
    ]
    before = world.positions.copy()
    assert world.retire(keep=2) == 2  # keyframes 0 and 1 leave: points 0, 1 with them
    assert [kf.id for kf in world.keyframes] == [2, 3]
    assert [(r.id, r.frame) for r in world.retired] == [(0, 0), (1, 1)]
    assert world.keyframes_made == 4 and world.compactions == 1
    # points 2, 3, 4 are kept, renumbered 0, 1, 2 with their values; 5 (culled) is gone
    np.testing.assert_array_equal(world.positions, before[[2, 3, 4]])
    assert world.descriptors[:, 0].tolist() == [2, 3, 4] and world.found.tolist() == [3, 4, 5]
    assert world.keyframes[0].point_ids.tolist() == [0, 1, -1]
    assert world.keyframes[1].point_ids.tolist() == [1, 2]
    assert len(world) == 3 and world.retire(keep=2) == 0
    # the arrays were compacted into their own buffers: the next points append after them
    ids = world.add_points(np.ones((2, 3)), np.zeros((2, 32), np.uint8), 4)
    assert ids.tolist() == [3, 4] and world.positions[:3].tolist() == before[[2, 3, 4]].tolist()


def test_compaction_waits_for_a_quarter_of_the_kept_keyframes() -> None:
    world = Map()
    world.add_points(np.zeros((10, 3)), np.zeros((10, 32), np.uint8), 0)
    world.keyframes = [keyframe(k, [k]) for k in range(10)]
    world.retire(keep=8)  # 2 retired: a quarter of 8 → compacted
    assert world.compactions == 1 and len(world.positions) == 8
    world.keyframes.append(keyframe(10, [7]))
    world.retire(keep=8)  # 1 retired since: the points stay until a quarter has left
    assert world.compactions == 1 and len(world.positions) == 8
    assert world.keyframes[0].point_ids.tolist() == [1]  # still the old numbering
    world.keyframes.append(keyframe(11, [7]))
    world.retire(keep=8)
    assert world.compactions == 2 and len(world.positions) == 6
    assert [kf.point_ids[0] for kf in world.keyframes] == [0, 1, 2, 3, 4, 5, 5, 5]
