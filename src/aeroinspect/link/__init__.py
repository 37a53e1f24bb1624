"""Pose out to the flight controller: frame conversion, MAVLink 2, the plain UDP text."""

from aeroinspect.link.frames import (
    CAMERA_TO_BODY,
    PoseOutput,
    camera_to_ned,
    covariance,
    udp_text,
)
from aeroinspect.link.mavlink import MavlinkLink, PeerStatus
from aeroinspect.link.udp import UdpTextLink

__all__ = [
    "CAMERA_TO_BODY",
    "MavlinkLink",
    "PeerStatus",
    "PoseOutput",
    "UdpTextLink",
    "camera_to_ned",
    "covariance",
    "udp_text",
]
