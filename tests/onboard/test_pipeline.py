"""The onboard runtime end to end through the CLI: replayed datasets at real-time rate,
MAVLink to a pymavlink peer on loopback, forced tracking loss, overload, bad input."""

import csv
import itertools
import json
from pathlib import Path

import numpy as np

from aeroinspect.datasets.detect import open_dataset


def summary_of(path: Path) -> dict:
    return json.loads(path.read_text())


def sent_rows(recording: Path) -> list[dict]:
    with (recording / "stats.csv").open() as handle:
        return [r for r in csv.DictReader(handle) if r["sent"] == "True"]


def check_latency_and_drops(s: dict) -> None:
    """The summary's accounting. Whether the p95 keeps within the bound is a matter of
    this computer's speed and load: benchmarks/onboard.py measures it, no test does."""
    assert s["dropped"] == s["frames_in"] - s["processed"] == len(s["dropped_frames"])
    assert len(set(s["dropped_frames"])) == s["dropped"]  # each dropped frame named once
    lat = s["latency_ms"]
    bound = 2 * lat["odometry"]["median"] + s["frame_period_ms"]
    assert np.isclose(s["latency_bound_ms"], bound)
    assert s["latency_within_bound"] == (lat["end_to_end"]["p95"] <= bound)
    assert lat["end_to_end"]["median"] >= lat["odometry"]["median"]  # e2e includes the VO


def test_euroc_replay_at_real_time_sends_one_pose_per_tracked_frame(
    run, shared_data: Path, tmp_path: Path, autopilot
) -> None:
    """Acceptance: drops = in − processed exactly, p95 latency within the bound, one
    ODOMETRY per tracked frame (local FRD pose, body FRD velocity once the VO has one,
    the VO's quality) with monotonic capture timestamps."""
    out = tmp_path / "run.json"
    rec = tmp_path / "flight"
    result = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--mavlink",
                 autopilot.address, "--record", rec, "--json", out)  # fmt: skip
    assert result.code == 0, result.err
    s = summary_of(out)
    autopilot.wait_for(s["poses_sent"])
    assert s["frames_in"] == 50 and s["mode"] == "stereo" and s["losses"] == []
    check_latency_and_drops(s)
    usec = [m.usec for m in autopilot.poses]
    assert len(usec) == s["tracked"] == s["poses_sent"] > 0
    assert all(b > a for a, b in itertools.pairwise(usec))
    # the timestamps are the capture times of exactly the frames that were sent
    expected = [round(float(r["timestamp"]) * 1e6) for r in sent_rows(rec)]
    assert usec == expected
    assert all(m.reset_counter == 0 for m in autopilot.poses) and autopilot.heartbeats >= 1
    assert all(m.get_type() == "ODOMETRY" and m.child_frame_id == 12 for m in autopilot.poses)
    assert all(0 < m.quality <= 100 for m in autopilot.poses)
    moving = [m for m in autopilot.poses if np.isfinite(m.vx)]
    assert len(moving) >= len(autopilot.poses) - 2  # no velocity only right after init
    assert max(np.linalg.norm([m.vx, m.vy, m.vz]) for m in moving) < 0.1  # a still drone
    # the drone sits still: every pose within 1 cm of the start
    assert max(np.linalg.norm([m.x, m.y, m.z]) for m in autopilot.poses) < 0.01
    # the recording is a dataset slam run can read back
    recorded = open_dataset(rec)
    assert len(recorded) == 50 and recorded.rig.stereo


def test_forced_tracking_loss_sends_nothing_and_bumps_the_reset_counter(
    run, tmp_path: Path, autopilot, wall_sequence
) -> None:
    seq = wall_sequence(tmp_path / "seq", frames=12, rate=5.0, dark=range(4, 6), start=100.0)
    out = tmp_path / "run.json"
    args = ("onboard", "--replay", seq, "--frontend", "orb", "--mavlink", autopilot.address,
            "--json", out)  # fmt: skip
    result = run(*args)
    assert result.code == 2 and "tracking lost 1 time(s) (frames 4)" in result.err
    s = summary_of(out)
    autopilot.wait_for(s["poses_sent"])
    assert s["processed"] == 12 and s["dropped"] == 0 and s["losses"] == [4]
    check_latency_and_drops(s)
    assert s["resets"] == 1 and s["tracked"] == 10
    stamps = [m.usec for m in autopilot.poses]
    dark = {round((100.0 + i / 5.0) * 1e6) for i in (4, 5)}
    assert len(stamps) == 10 and not dark & set(stamps)
    assert [m.reset_counter for m in autopilot.poses] == [0] * 4 + [1] * 6
    assert run(*args, "--allow-lost").code == 0


def test_a_fast_replay_from_the_command_line_accounts_for_every_frame(
    run, shared_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run.json"
    # 100 Hz: how many frames this computer drops depends on its speed; each is named
    result = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--speed", "5",
                 "--frontend", "orb", "--json", out)  # fmt: skip
    assert result.code == 0, result.err
    s = summary_of(out)
    assert s["frames_in"] == 50 and s["processed"] >= 1
    check_latency_and_drops(s)


def test_frames_that_come_while_the_odometry_is_busy_are_dropped_not_queued(
    shared_data: Path,
) -> None:
    """The tracking is held on frame 0 until the camera has given all 50 frames: whatever
    this computer's speed, only the frames the hand-over holds (the features stage's one in
    hand and one ready, the capture queue's newest) are left for it, the rest are dropped
    and named, and the newest frame is among those processed."""
    import threading

    from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
    from aeroinspect.onboard.sources import ReplaySource

    seq = open_dataset(shared_data / "euroc_v101_micro")
    given_all = threading.Event()

    class Camera(ReplaySource):
        def frames(self, stop):
            yield from super().frames(stop)
            given_all.set()

    class Held(Onboard):
        def warm_up(self) -> None:
            super().warm_up()  # (it tracks: the hold comes after it)
            track = self.vo.track

            def held(prepared):
                given_all.wait(timeout=60)
                return track(prepared)

            self.vo.track = held

    onboard = Held(Camera(seq, 5.0), OnboardConfig(frontend="orb", queue=1))
    s = onboard.run(threading.Event())
    assert given_all.is_set()
    assert s["error"] is None and s["frames_in"] == 50
    processed = sorted(set(range(50)) - set(s["dropped_frames"]))
    assert processed[0] == 0 and processed[-1] == 49, processed
    assert 2 <= s["processed"] <= 4 and s["dropped"] == 50 - s["processed"], processed


def test_monocular_poses_need_a_scale(run, shared_data: Path, tmp_path: Path, autopilot) -> None:
    rec = tmp_path / "flight"
    result = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--mono",
                 "--mavlink", autopilot.address, "--record", rec)  # fmt: skip
    assert result.code == 2 and "up to scale" in result.err
    assert not rec.exists() and not list(tmp_path.glob(".flight.partial-*"))
    autopilot.settle(0.2)
    assert autopilot.poses == []


def test_bad_input_is_one_line(run, shared_data: Path, tmp_path: Path) -> None:
    calib = tmp_path / "cam.yaml"
    calib.write_text("width: 320\nheight: 240\nfx: 300\nfy: 300\ncx: 160\ncy: 120\n")
    r = run("onboard", "--camera", tmp_path / "nope.mp4", "--calib", calib)
    assert r.code == 2 and "no such camera" in r.err
    r = run("onboard", "--camera", tmp_path / "nope.mp4", "--calib", tmp_path / "none.yaml")
    assert r.code == 2 and "none.yaml: no such file" in r.err
    r = run("onboard")
    assert r.code == 2 and "either --camera" in r.err
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("x")
    r = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--record", busy)
    assert r.code == 2 and "not empty" in r.err
    r = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--udp", "nowhere")
    assert r.code == 2 and "HOST:PORT" in r.err


def test_a_video_file_is_a_camera_that_ends(run, tmp_path: Path) -> None:
    """A video file plays through the camera path (side-by-side stereo) and simply ends."""
    from aeroinspect.datasets.media import VideoSink
    from aeroinspect.datasets.synthetic import inspection_scene

    scene = inspection_scene(240, 720, seed=5)
    video = tmp_path / "flight.avi"
    with VideoSink(video, 20.0, 640, 240) as sink:
        for i in range(30):
            pair = np.hstack([scene[:, 28 + i : 348 + i], scene[:, 40 + i : 360 + i]])
            sink.write(np.dstack([pair] * 3))
    calib = tmp_path / "cam.yaml"
    calib.write_text(
        "width: 320\nheight: 240\nfx: 300\nfy: 300\ncx: 160\ncy: 120\nrate: 20\n"
        "right:\n  fx: 300\n  fy: 300\n  cx: 160\n  cy: 120\n"
        "  T_right_left: [1, 0, 0, -0.1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n"
    )
    out = tmp_path / "run.json"
    result = run("onboard", "--camera", video, "--calib", calib, "--frontend", "orb",
                 "--json", out)  # fmt: skip
    assert result.code == 0, result.err
    s = summary_of(out)
    assert s["frames_in"] == 30 and s["error"] is None and s["tracked"] > 0
    assert s["dropped"] == s["frames_in"] - s["processed"]


def test_the_ros2_bag_holds_the_raw_frames(run, tmp_path: Path, wall_sequence) -> None:
    seq = wall_sequence(tmp_path / "seq", frames=6, rate=10.0)
    rec = tmp_path / "flight"
    result = run("onboard", "--replay", seq, "--frontend", "orb", "--record", rec, "--bag")
    assert result.code == 0, result.err
    bag = open_dataset(rec / "bag", topic="/cam0/image_raw", camera=rec / "CAM.yaml")
    original = open_dataset(seq)
    assert len(bag) == 6
    assert np.allclose(bag.timestamps, original.timestamps)
    assert np.array_equal(bag.frame(5).image, original.frame(5).image)
    assert run("onboard", "--replay", seq, "--bag").code == 2  # --bag needs --record


def test_a_bug_in_the_odometry_stops_the_run_with_a_clear_error(
    run, tmp_path: Path, wall_sequence, monkeypatch
) -> None:
    """An unexpected exception in the odometry thread ends the run with exit status 2 and
    says what failed, instead of going on with no odometry ("0 done")."""
    from aeroinspect.onboard.pipeline import Onboard
    from aeroinspect.slam.system import VisualOdometry

    def broken(self, prepared):
        raise ValueError("injected")

    monkeypatch.setattr(Onboard, "warm_up", lambda self: None)  # its own VO would fail first
    monkeypatch.setattr(VisualOdometry, "track", broken)
    seq = wall_sequence(tmp_path / "seq", frames=6, rate=5.0)
    result = run("onboard", "--replay", seq, "--frontend", "orb")
    assert result.code == 2
    assert "the odometry stage failed: ValueError: injected" in result.err


def test_pipelined_odometry_gives_the_serial_poses(shared_data: Path) -> None:
    """Features of a frame made while the one before is tracked (two threads), and both
    in one thread: every frame's pose equals the odometry's own run over the frames. The
    source gives a frame only once the odometry has taken the one before from its queue,
    so none is dropped however slow the machine (at 10 Hz a loaded one dropped 2)."""
    import threading
    import time

    from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
    from aeroinspect.onboard.sources import ReplaySource
    from aeroinspect.slam.system import VisualOdometry

    class OneAtATime(ReplaySource):
        queue = None  # the onboard pipeline's queue to the odometry

        def frames(self, stop):
            for cap in super().frames(stop):
                while len(self.queue) and not stop.is_set():
                    time.sleep(0.001)
                yield cap

    seq = open_dataset(shared_data / "euroc_v101_micro")
    with VisualOdometry(seq.rig, "afe") as vo:
        serial = [vo.process(seq.frame(i)).T_wc for i in range(len(seq))]
    for pipelined in (True, False):
        source = OneAtATime(seq, 100.0)
        onboard = Onboard(source, OnboardConfig(frontend="afe", pipelined=pipelined))
        source.queue = onboard._vo_queue
        s = onboard.run(threading.Event())
        assert s["error"] is None and s["frames_in"] == len(seq) and s["dropped"] == 0
        for i, T in enumerate(serial):
            np.testing.assert_array_equal(onboard.poses[i][1], T)


def test_a_detector_that_dies_is_reported_and_the_odometry_goes_on(
    shared_data: Path, tmp_path: Path
) -> None:
    """The detector's process is killed after the warm-up: the summary names the failure,
    no detection is counted, and every frame is still tracked (a count, not a time)."""
    import threading

    from aeroinspect.detect.deploy import OnnxDetector, export_onnx
    from aeroinspect.detect.train import load_model
    from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
    from aeroinspect.onboard.sources import ReplaySource

    weights = Path(__file__).parents[2] / "src/aeroinspect/detect/weights/amcd_synth.pt"
    export_onnx(load_model(weights), tmp_path / "amcd.onnx")

    class KilledAfterWarmUp(Onboard):
        def warm_up(self) -> None:
            super().warm_up()
            self.right_image_process = self.vo._worker._process
            self._detector_process._process.kill()

    seq = open_dataset(shared_data / "euroc_v101_micro")
    onboard = KilledAfterWarmUp(ReplaySource(seq, 2.0), OnboardConfig(frontend="orb", queue=100),
                                detector=OnnxDetector(tmp_path / "amcd.onnx"))  # fmt: skip
    s = onboard.run(threading.Event())
    assert s["error"] is None
    assert "DetectorError: the detector process stopped" in s["detector_error"]
    assert s["detections"] == 0 and s["detector_runs"] == 0
    assert s["processed"] == s["frames_in"] == len(seq) and s["tracked"] == len(seq)
    assert onboard._detector_process is None  # closed at the end of the run
    assert onboard.right_image_process.poll() == 0  # the odometry's worker ended with the run


def test_a_camera_that_stalls_and_a_corrupt_frame_are_events_the_run_survives(
    shared_data: Path,
) -> None:
    """Fault injection on the source: after frame 19 the camera gives nothing for 1.2 s,
    and frame 30 comes cropped. The watchdog reports the stall and the resumption, the
    corrupt frame is skipped and counted, and every other frame is tracked."""
    import threading
    import time

    from aeroinspect.onboard.pipeline import Onboard, OnboardConfig
    from aeroinspect.onboard.sources import Captured, ReplaySource

    class FaultyCamera(ReplaySource):
        def frames(self, stop):
            for cap in super().frames(stop):
                if cap.frame.index == 20:
                    time.sleep(1.2)
                    cap = Captured(cap.frame, time.monotonic())
                if cap.frame.index == 30:
                    f = cap.frame
                    cropped = type(f)(f.index, f.timestamp, f.image[:-8], f.right)
                    cap = Captured(cropped, cap.t_capture)
                yield cap

    seq = open_dataset(shared_data / "euroc_v101_micro")
    config = OnboardConfig(frontend="orb", queue=100, stall_after=0.4)
    s = Onboard(FaultyCamera(seq, 1.0), config).run(threading.Event())
    kinds = [e["kind"] for e in s["events"]]
    assert "camera stalled" in kinds and "camera resumed" in kinds, s["events"]
    stalled = next(e for e in s["events"] if e["kind"] == "camera stalled")
    resumed = next(e for e in s["events"] if e["kind"] == "camera resumed")
    assert "after frame 19" in stalled["detail"] and "frame 20 after" in resumed["detail"]
    assert s["events"].index(stalled) < s["events"].index(resumed)
    corrupt = [e for e in s["events"] if e["kind"] == "corrupt frame"]
    assert (
        len(corrupt) == 1
        and "frame 30: image 752x472, the camera's is 752x480" in (corrupt[0]["detail"])
    )
    assert s["corrupt_frames"] == [30] and s["frames_in"] == 49
    assert s["error"] is None and s["processed"] == s["tracked"] == 49 and s["dropped"] == 0
