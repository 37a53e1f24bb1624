"""Helpers for the onboard tests: a pymavlink autopilot on loopback and small sequences."""

import socket
import threading
import time

import pytest

from aeroinspect.link.mavlink import mavutil


class Autopilot:
    """Listens on a free loopback port and keeps every pose message (ODOMETRY, the default,
    or VISION_POSITION_ESTIMATE)."""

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
            if msg.get_type() == "ODOMETRY":
                msg.usec = msg.time_usec  # read like VISION_POSITION_ESTIMATE's
                self.poses.append(msg)
            elif msg.get_type() == "VISION_POSITION_ESTIMATE":
                self.poses.append(msg)
            elif msg.get_type() == "HEARTBEAT":
                self.heartbeats += 1

    def settle(self, seconds: float = 0.3) -> None:
        time.sleep(seconds)

    def wait_for(self, poses: int, timeout: float = 30.0) -> None:
        """Until ``poses`` poses have come in (the sender's own count): loopback UDP is
        not instantaneous on a loaded machine, and no fixed wait is long enough."""
        end = time.monotonic() + timeout
        while len(self.poses) < poses and time.monotonic() < end:
            time.sleep(0.02)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.conn.close()


@pytest.fixture
def autopilot():
    ap = Autopilot()
    yield ap
    ap.close()
