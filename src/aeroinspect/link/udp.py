"""The plain UDP text datagram of the thesis' Appendix B (for a MAVROS bridge)."""

import socket

import numpy as np

from aeroinspect.errors import ConfigError
from aeroinspect.link.frames import udp_text


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"UDP address {text!r}: expected HOST:PORT")
    return host, int(port)


class UdpTextLink:
    """Sends ``"x z -y"`` of each tracked camera position (see :func:`udp_text`)."""

    def __init__(self, address: str, scale: float = 1.0) -> None:
        self.target = parse_address(address)
        self.scale = scale
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = self.failed = 0

    def send_pose(self, T_wc: np.ndarray) -> None:
        try:
            self.sock.sendto(udp_text(T_wc, self.scale).encode(), self.target)
        except (BlockingIOError, ConnectionRefusedError):
            self.failed += 1  # no listener, or a full buffer: counted, not worth a stall
            return
        self.sent += 1

    def close(self) -> None:
        self.sock.close()
