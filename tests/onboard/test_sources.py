"""Live sources: an MJPEG-over-HTTP camera that dies, comes back and dies for good; and a
replay stopped by SIGINT or SIGTERM. Both must leave a complete, readable recording."""

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from aeroinspect.datasets.detect import open_dataset

W, H = 320, 240


@contextmanager
def camera(tmp_path: Path, up: float, down: float, up_again: float) -> Iterator[str]:
    """The URL of a camera process (mjpeg_camera.py) with that outage schedule."""
    port_file = tmp_path / "port"
    script = Path(__file__).with_name("mjpeg_camera.py")
    proc = subprocess.Popen([sys.executable, str(script), str(port_file), str(up), str(down),
                             str(up_again)])  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not port_file.is_file() or not port_file.read_text():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        yield f"http://127.0.0.1:{port_file.read_text()}/stream.mjpg"
    finally:
        proc.kill()
        proc.wait()


def calib(path: Path) -> Path:
    path.write_text(
        f"width: {W}\nheight: {H}\nfx: 300\nfy: 300\ncx: 160\ncy: 120\nrate: 20\n"
        "right:\n  fx: 300\n  fy: 300\n  cx: 160\n  cy: 120\n"
        "  T_right_left: [1, 0, 0, -0.1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n"
    )
    return path


def test_camera_lost_retries_then_exits_with_a_complete_recording(run, tmp_path: Path) -> None:
    rec, out = tmp_path / "flight", tmp_path / "run.json"
    with camera(tmp_path, 4.0, 0.8, 1.5) as url:
        result = run("onboard", "--camera", url,
                     "--calib", calib(tmp_path / "cam.yaml"), "--frontend", "orb",
                     "--camera-timeout", "2", "--record", rec, "--json", out)  # fmt: skip
    assert result.code == 2
    assert "no frame for 2 s" in result.err and "recording in" in result.err
    assert "reconnecting" in result.err
    s = json.loads(out.read_text())
    assert s["camera_reconnects"] >= 1 and s["frames_in"] >= 20
    assert s["dropped"] == s["frames_in"] - s["processed"] and s["tracked"] > 0
    summary = json.loads((rec / "onboard.json").read_text())
    assert summary["recording"]["frames"] == s["frames_in"]
    recorded = open_dataset(rec)
    assert len(recorded) == s["frames_in"] and recorded.rig.stereo
    assert recorded.frame(len(recorded) - 1).image.shape == (H, W, 3)  # as the camera gave it


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_signal_flushes_the_recording(shared_data: Path, tmp_path: Path, name: str) -> None:
    rec = tmp_path / "flight"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "aeroinspect", "onboard", "--replay",
         str(shared_data / "euroc_v101_micro"), "--speed", "0.2", "--frontend", "orb",
         "--record", str(rec)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".flight.partial-*/mav0/cam0/data/*.png")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(getattr(signal, name))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert f"{name}: stopping" in err
    summary = json.loads((rec / "onboard.json").read_text())
    assert summary["interrupted"] and 0 < summary["frames_in"] < 50
    assert summary["recording"]["complete"] is True
    assert len(open_dataset(rec)) == summary["recording"]["frames"] == summary["frames_in"]
