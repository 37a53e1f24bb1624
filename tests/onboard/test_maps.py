"""Maps in the onboard runtime (issue 23): a flight saves its map, a later one localises
in it and flies in the first one's world frame; what a map cannot do is refused."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.sim.glide import Glide, render_glide
from aeroinspect.trajectory import read_tum

FIRST = Glide(start=(1.0, 0.0, 0.0), heading=0.0, velocity=(0.3, 0.0, 0.0), yaw_rate=0.0,
              frames=40)  # fmt: skip


@pytest.mark.slow
def test_a_later_flight_localises_in_the_saved_map_and_flies_in_its_frame(
    run, tmp_path: Path
) -> None:
    """The second flight starts 0.3 m along the first one's path, where the first was
    at frame 20: its poses are in the first flight's frame (its first camera pose), within
    3 cm of the truth there — not at the origin, as a new map would put them."""
    render_glide(tmp_path / "first", FIRST)
    later = replace(FIRST, start=(1.3, 0.0, 0.0), frames=20)
    render_glide(tmp_path / "second", later)
    saved = tmp_path / "vessel.aimap"
    one = run("onboard", "--replay", tmp_path / "first", "--save-map", saved,
              "--json", tmp_path / "one.json")  # fmt: skip
    assert one.code == 0, one.err
    s1 = json.loads((tmp_path / "one.json").read_text())
    assert s1["map_saved"] == str(saved) and saved.is_file() and s1["map_loaded"] is None
    # half speed: relocalisation takes longer than a frame, and how many frames come
    # meanwhile (dropped) depends on this computer
    two = run("onboard", "--replay", tmp_path / "second", "--load-map", saved, "--speed",
              "0.5", "--record", tmp_path / "rec", "--json", tmp_path / "two.json")  # fmt: skip
    assert two.code == 0, two.err
    s2 = json.loads((tmp_path / "two.json").read_text())
    assert s2["map_loaded"] == str(saved) and s2["localised"] is True and s2["losses"] == []
    assert s2["tracked"] >= 3 and s2["resets"] == 0
    assert "localised in it" in two.out
    T0 = open_dataset(tmp_path / "first").groundtruth.matrices()[0]
    truth = open_dataset(tmp_path / "second").groundtruth
    poses = read_tum(tmp_path / "rec" / "poses.txt")
    in_map = np.linalg.inv(T0) @ truth.matrices()
    t_truth = truth.timestamps
    for t, p in zip(poses.timestamps, poses.positions, strict=True):
        k = int(np.argmin(np.abs(t_truth - t)))
        assert np.linalg.norm(p - in_map[k][:3, 3]) < 0.03
    assert np.linalg.norm(poses.positions[0]) > 0.25  # 0.3 m from the map's origin


def test_maps_need_stereo_and_a_bad_map_fails_before_the_camera(
    run, shared_data: Path, tmp_path: Path
) -> None:
    micro = shared_data / "euroc_v101_micro"
    mono = run("onboard", "--replay", micro, "--mono", "--save-map", tmp_path / "m.aimap")
    assert mono.code == 2 and "need stereo" in mono.err
    bad = tmp_path / "bad.aimap"
    bad.write_bytes(b"not a map")
    loaded = run("onboard", "--replay", micro, "--load-map", bad, "--json", tmp_path / "s.json")
    assert loaded.code == 2 and str(bad) in loaded.err and len(loaded.err.strip().splitlines()) == 1
    assert not (tmp_path / "s.json").exists()


@pytest.mark.slow
def test_a_map_of_another_camera_is_one_line(run, shared_data: Path, tmp_path: Path) -> None:
    """EuRoC's map on the simulated camera: refused with one line before any frame."""
    euroc = tmp_path / "euroc.aimap"
    saved = run("onboard", "--replay", shared_data / "euroc_v101_micro", "--save-map", euroc)
    assert saved.code == 0, saved.err
    render_glide(tmp_path / "glide", replace(FIRST, frames=4))
    loaded = run("onboard", "--replay", tmp_path / "glide", "--load-map", euroc)
    assert loaded.code == 2 and str(euroc) in loaded.err
    assert len(loaded.err.strip().splitlines()) == 1


def test_the_autopilots_attitude_gives_the_frames_gravity_and_the_map_its_up(
    run, tmp_path: Path
) -> None:
    """An autopilot over MAVLink that streams a level ATTITUDE: every frame captured
    after it was heard carries gravity (the summary counts them), and the saved map's up
    is the level camera's −y in its world frame (the first camera's), as the glide's
    truth has it."""
    import socket
    import threading
    import time

    from aeroinspect.link.mavlink import mavutil
    from aeroinspect.slam.mapfile import load_map

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1,
                                           source_component=1)  # fmt: skip
    stop = threading.Event()

    def stream() -> None:  # as PX4 does: a heartbeat a second, the attitude at 50 Hz
        mav = mavutil.mavlink
        while not stop.is_set() and autopilot.recv_match(type="HEARTBEAT", timeout=0.1) is None:
            pass
        beat = 0.0
        while not stop.is_set():
            if time.monotonic() - beat > 1.0:
                autopilot.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                             0, 0, mav.MAV_STATE_ACTIVE)  # fmt: skip
                beat = time.monotonic()
            autopilot.mav.attitude_send(0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
            time.sleep(0.02)

    render_glide(tmp_path / "glide", replace(FIRST, frames=16))
    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    saved = tmp_path / "level.aimap"
    try:
        # half speed: the link hears the autopilot before most frames come
        out = run("onboard", "--replay", tmp_path / "glide", "--speed", "0.5", "--mavlink",
                  f"udpout:127.0.0.1:{port}", "--save-map", saved, "--json",
                  tmp_path / "s.json")  # fmt: skip
    finally:
        stop.set()
        thread.join()
        autopilot.close()
    assert out.code == 0, out.err
    m = json.loads((tmp_path / "s.json").read_text())["mavlink"]
    assert m["attitudes_received"] > 0 and 0 < m["frames_with_gravity"] <= 16
    _, manifest = load_map(saved)
    T0 = open_dataset(tmp_path / "glide").groundtruth.matrices()[0]
    truth_up = T0[:3, :3].T @ [0.0, 0.0, 1.0]  # the world's up in the first camera's frame
    assert np.allclose(truth_up, [0.0, -1.0, 0.0], atol=1e-6)
    assert np.degrees(np.arccos(np.dot(manifest["up"], truth_up))) < 1.0
