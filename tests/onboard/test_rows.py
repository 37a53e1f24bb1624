"""Per-frame records in columns: rows read back as they were appended."""

import numpy as np
import pytest

from aeroinspect.onboard.rows import PoseTrack, RowLog


def test_rows_read_back_with_their_own_keys_and_types() -> None:
    log = RowLog()
    rows = [
        {"frame": 0, "state": "initialising", "inliers": 0, "keyframe": False, "ms": 1.5},
        {"frame": 1, "state": "tracking", "inliers": 212, "keyframe": True, "ms": 2.25,
         "sent": 1},
        {"frame": 2, "state": "lost", "inliers": None, "keyframe": False, "ms": 3},
    ]  # fmt: skip
    for row in rows:
        log.append(row)
    assert len(log) == 3 and log[1] == rows[1] and log[-1]["frame"] == 2
    back = list(log)
    assert back[0] == rows[0] and "sent" not in back[0]  # a key the row lacked stays absent
    assert back[2]["inliers"] is None and back[2]["ms"] == 3.0  # int into a float column
    assert type(back[1]["frame"]) is int and type(back[1]["keyframe"]) is bool
    np.testing.assert_array_equal(log.column("inliers"), [0, 212, np.nan])
    with pytest.raises(KeyError):
        log.column("state")
    with pytest.raises(IndexError):
        log[3]


def test_a_column_that_meets_text_keeps_what_it_held() -> None:
    log = RowLog()
    for i in range(100):
        log.append({"how": i if i < 70 else f"motion ({i})"})
    assert log[5]["how"] == 5 and log[99]["how"] == "motion (99)"
    assert [r["how"] for r in log][68:72] == [68, 69, "motion (70)", "motion (71)"]


def test_poses_by_frame_index() -> None:
    track = PoseTrack()
    T = np.eye(4)
    track.set(3, 0.15, T * 2)
    track.setdefault(3, 9.0, T)  # has one: kept
    track.setdefault(1, np.nan, T)  # a back-filled pose without a time: not in the timed
    track.set(1000, 50.0, T)  # the arrays grow
    t, poses = track.timed()
    np.testing.assert_array_equal(t, [0.15, 50.0])
    np.testing.assert_array_equal(poses[0], T * 2)
    assert 1 in track and 2 not in track and 5000 not in track
    t3, T3 = track[3]
    assert t3 == 0.15 and np.array_equal(T3, T * 2)
    with pytest.raises(KeyError):
        track[2]
    with pytest.raises(ValueError):
        track.set(-1, 0.0, T)
