"""Helpers for the onboard tests: a pymavlink autopilot on loopback and small sequences."""

import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.euroc import write_euroc
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.link.mavlink import mavutil


class Autopilot:
    """Listens on a free loopback port and keeps every VISION_POSITION_ESTIMATE."""

    def __init__(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}")
        self.poses: list = []
        self.heartbeats = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    @property
    def address(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def _listen(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.get_type() == "VISION_POSITION_ESTIMATE":
                self.poses.append(msg)
            elif msg.get_type() == "HEARTBEAT":
                self.heartbeats += 1

    def settle(self, seconds: float = 0.3) -> None:
        time.sleep(seconds)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.conn.close()


@pytest.fixture
def autopilot():
    ap = Autopilot()
    yield ap
    ap.close()


@pytest.fixture
def wall_sequence():
    return _wall_sequence


def _wall_sequence(path: Path, frames: int, rate: float, dark: range = range(0)) -> Path:
    """A stereo EuRoC sequence of a textured wall (12 px disparity) sliding 1 px per frame
    at ``rate`` Hz; frames in ``dark`` are flat grey (the lights went out)."""
    cam = PinholeCamera(400.0, 400.0, 320.0, 240.0, (640, 480))
    T = np.eye(4)
    T[0, 3] = -0.1
    scene = inspection_scene(480, 720, seed=5)
    out = []
    for i in range(frames):
        if i in dark:
            left = right = np.full((480, 640), 90, np.uint8)
        else:
            left = np.ascontiguousarray(scene[:, 28 + i : 668 + i])
            right = np.ascontiguousarray(scene[:, 40 + i : 680 + i])  # 12 px to the left
        out.append(Frame(i, 100.0 + i / rate, left, right))
    write_euroc(path, out, CameraRig(cam, rate, cam, T))
    return path
