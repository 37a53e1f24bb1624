"""Maps on disk (issue 23): the round trip, the files a reader refuses, and localisation
in a saved map (KITTI_sequence_1, stereo `afe`)."""

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.errors import InputError
from aeroinspect.slam import mapfile
from aeroinspect.slam.system import VisualOdometry, run_stereo
from aeroinspect.slam.tracking import TrackerConfig

KITTI = "kitti_odom_snippets/KITTI_sequence_1"


@pytest.fixture(scope="module")
def mapped(shared_data: Path, tmp_path_factory) -> tuple[Path, object, VisualOdometry]:
    """KITTI tracked once with a bounded map (some keyframes retired), its map saved; the
    run's result; and the odometry, whose map is the one saved."""
    sequence = open_dataset(shared_data / KITTI)
    out = tmp_path_factory.mktemp("map") / "kitti.aimap"
    config = TrackerConfig(max_keyframes=20, mapping="inline")
    with VisualOdometry(sequence.rig, "afe", config, where=str(sequence.path)) as vo:
        from aeroinspect.slam.system import _track

        result = _track(sequence, vo, None)
        vo.save_map(out, str(sequence.path))
        return out, result, vo


def test_a_map_round_trips_exactly(mapped) -> None:
    path, result, vo = mapped
    m = vo.tracker.map
    assert m.retired and m.compactions > 0  # the bounded map's parts are in the file too
    loaded, manifest = mapfile.load_map(path)
    for name in mapfile.POINT_ARRAYS:
        a, b = getattr(m, name), getattr(loaded, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert len(loaded.keyframes) == len(m.keyframes) == manifest["counts"]["keyframes"]
    for a, b in zip(m.keyframes, loaded.keyframes, strict=True):
        assert (a.id, a.frame, a.timestamp) == (b.id, b.frame, b.timestamp)
        for name in ("T_wc", *mapfile.KEYPOINT_ARRAYS):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), name
    assert [(r.id, r.frame, r.timestamp) for r in m.retired] == [
        (r.id, r.frame, r.timestamp) for r in loaded.retired]  # fmt: skip
    assert all(np.array_equal(a.T_wc, b.T_wc) for a, b in zip(m.retired, loaded.retired,
                                                              strict=True))  # fmt: skip
    for name in mapfile.COUNTERS:
        assert getattr(loaded, name) == getattr(m, name), name
    assert manifest["version"] == mapfile.VERSION and manifest["frontend"] == "afe"
    assert manifest["camera"] == mapfile.camera_dict(vo.camera)
    assert len(result.trajectory) == 51


def _rewrite(src: Path, dst: Path, manifest=None, arrays: dict | None = None) -> Path:
    """A copy of the map file with its manifest or some arrays replaced."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            name = item.filename.removesuffix(".npy")
            if item.filename == "manifest.json" and manifest is not None:
                data = json.dumps(manifest(json.loads(data))).encode()
            elif arrays and name in arrays:
                buffer = io.BytesIO()
                np.save(buffer, arrays[name])
                data = buffer.getvalue()
            zout.writestr(item, data)
    return dst


def test_a_bad_map_file_is_one_line_with_exit_2(run, mapped, shared_data: Path,
                                                tmp_path: Path) -> None:  # fmt: skip
    path = mapped[0]
    truncated = tmp_path / "cut.aimap"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    future = _rewrite(path, tmp_path / "future.aimap", manifest=lambda m: {**m, "version": 2})
    foreign = _rewrite(path, tmp_path / "foreign.aimap", manifest=lambda m: {**m, "format": "x"})
    noise = tmp_path / "noise.aimap"
    noise.write_bytes(b"\x00" * 300)
    damaged = _rewrite(path, tmp_path / "damaged.aimap", arrays={"origin": np.zeros(3)})
    cases = [
        (truncated, "not a map file, or a truncated one"),
        (future, "map format version 2 is newer than this aeroinspect reads (1)"),
        (foreign, "not an aeroinspect map"),
        (noise, "not a map file"),
        (damaged, "a damaged map file (origin is float64 (3,), the manifest says int64"),
        (tmp_path / "none.aimap", "no such map file"),
    ]
    for bad, message in cases:
        out = tmp_path / f"{bad.stem}.txt"
        result = run("slam", "run", shared_data / KITTI, "-o", out, "--load-map", bad)
        assert result.code == 2 and message in result.err, (bad, result.err)
        assert len(result.err.strip().splitlines()) == 1 and str(bad) in result.err
        assert not out.exists()
    other = run("slam", "run", shared_data / "euroc_v101_micro", "-o", tmp_path / "e.txt",
                "--load-map", path)  # fmt: skip
    assert other.code == 2 and "the map is of a 1226×370 camera, this one is 752×480" in other.err
    learned = run("slam", "run", shared_data / KITTI, "-o", tmp_path / "l.txt", "--load-map",
                  path, "--frontend", "learned")  # fmt: skip
    assert learned.code == 2 and "uint8 descriptors (front end afe)" in learned.err
    mono = run("slam", "run", shared_data / KITTI, "-o", tmp_path / "m.txt", "--mono",
               "--load-map", path)  # fmt: skip
    assert mono.code == 2 and "need stereo" in mono.err


def test_a_second_flight_localises_in_the_saved_map(mapped, shared_data: Path) -> None:
    """The same frames in the saved map, which keeps only the keyframes of the flight's
    second half: the frames before them find nothing to localise in (and are not
    losses); from there on, once ``reloc_confirm`` relocalisations in a row agree,
    every frame is tracked, none adds a keyframe, and every pose lies in the first
    flight's world frame: where the map has a keyframe of the same frame (refined by
    local BA), within 2 cm of it (KITTI's car moves ~1 m a frame)."""
    path, _, vo = mapped
    kept_from = vo.tracker.map.keyframes[0].frame
    sequence = open_dataset(shared_data / KITTI)
    again = run_stereo(sequence, "afe", TrackerConfig(mapping="inline"), load_map=path)
    states = [r["state"] for r in again.stats]
    start = states.index("tracking")
    confirm = TrackerConfig().reloc_confirm
    assert kept_from - 10 <= start <= kept_from + confirm - 1 and again.lost_at is None
    assert set(states[start:]) == {"tracking"} and again.stats[start]["how"] == "relocalised"
    assert sum(r["keyframe"] for r in again.stats) == 0
    assert len(again.trajectory) == 51 - start
    in_map = {kf.frame: kf.T_wc[:3, 3] for kf in vo.tracker.map.keyframes}
    frames = [r["frame"] for r in again.stats[start:]]
    gap = [np.linalg.norm(p - in_map[f]) for f, p in zip(frames, again.trajectory.positions,
                                                          strict=True) if f in in_map]  # fmt: skip
    assert len(gap) >= 15 and max(gap) < 0.02, gap


def test_a_map_without_a_camera_of_this_kind_is_refused_before_tracking(mapped) -> None:
    manifest = mapfile.read_manifest(mapped[0])
    camera = mapped[2].camera
    from dataclasses import replace

    with pytest.raises(InputError, match=r"another camera \(baseline 0\.537"):
        mapfile.check_camera(manifest, replace(camera, baseline=0.12), mapped[0], True)
    with pytest.raises(InputError, match=r"another camera \(fx"):
        mapfile.check_camera(manifest, replace(camera, fx=camera.fx * 1.01), mapped[0], True)


def test_a_saved_maps_up_is_the_frames_gravity_in_the_output_frame(mapped, tmp_path) -> None:
    """Where the tracked frames had gravity, the map's up is the mean they gave, summed
    in the trajectory's world frame: written as it is, or turned into ``frame`` when one
    is given, whatever anchor a reset left (it is not applied twice)."""
    from scipy.spatial.transform import Rotation

    _, _, vo = mapped
    saved_up, saved_anchor = vo._up.copy(), vo._anchor
    F = np.eye(4)
    F[:3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    anchor = np.eye(4)
    anchor[:3, :3] = Rotation.from_euler("z", 50, degrees=True).as_matrix()
    try:
        vo._up, vo._anchor = np.array([0.0, -2.0, 0.0]), anchor  # two frames' worth
        plain = vo.save_map(tmp_path / "plain.aimap")
        turned = vo.save_map(tmp_path / "turned.aimap", frame=F)
    finally:
        vo._up, vo._anchor = saved_up, saved_anchor
    assert np.allclose(plain["up"], [0.0, -1.0, 0.0])
    assert np.allclose(turned["up"], F[:3, :3] @ [0.0, -1.0, 0.0])
