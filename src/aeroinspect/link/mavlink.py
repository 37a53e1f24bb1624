"""MAVLink 2 to PX4 / ArduPilot: ``ODOMETRY`` (or ``VISION_POSITION_ESTIMATE``) per
tracked frame, a 1 Hz heartbeat, answers to the autopilot's ``TIMESYNC`` requests, and the
autopilot's own heartbeat, status and attitude read back (``ATTITUDE`` or
``ATTITUDE_QUATERNION``, asked for at ``attitude_hz`` with ``MAV_CMD_SET_MESSAGE_INTERVAL``
when the autopilot is first heard; its roll and pitch tell the odometry where gravity
points, :meth:`MavlinkLink.gravity`), never blocking. What the peer sends that
is not MAVLink, or does not decode, is ignored and counted (``PeerStatus.garbage``); an
enum value this pymavlink does not know is named by its number.

Timestamps are the capture time in UNIX microseconds (a camera source's clock), and the
link answers ``TIMESYNC`` requests with the UNIX time in nanoseconds, so that PX4's
timesync can map them onto its boot time (PX4 converts a companion's timestamps once
synced). A replayed dataset keeps its own timestamps."""

import logging
import os
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np

from aeroinspect.errors import ConfigError
from aeroinspect.link.frames import (
    CAMERA_TO_BODY,
    camera_to_ned,
    camera_to_odometry,
    covariance,
    gravity_in_camera,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # reads MAVLINK20 on import

log = logging.getLogger(__name__)

VIO_COMPONENT = mavutil.mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
# what decoding a peer's bytes can raise in pymavlink (a frame whose fields do not unpack)
UNDECODABLE = (mavutil.mavlink.MAVError, struct.error, ValueError, IndexError, UnicodeError)
MESSAGES = ("odometry", "vision")  # ODOMETRY, VISION_POSITION_ESTIMATE


@dataclass
class PeerStatus:
    """What the link heard from the other end."""

    heartbeats: int = 0
    last_heartbeat: float | None = None  # time.monotonic()
    system: int | None = None
    autopilot: str | None = None
    system_status: str | None = None
    battery_percent: int | None = None
    timesync_answered: int = 0
    garbage: int = 0  # bytes that did not parse as MAVLink, and messages that did not decode
    attitudes: int = 0  # ATTITUDE / ATTITUDE_QUATERNION messages heard
    roll: float | None = None  # rad, the newest
    pitch: float | None = None
    attitude_at: float | None = None  # time.monotonic() it came


def _enum_name(enum: str, value: int) -> str:
    """The name of ``value`` in the MAVLink enum, or ``ENUM(value)`` for a value this
    pymavlink does not know (a newer autopilot's)."""
    entry = mavutil.mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum}({value})"


class _Stream(mavutil.mavtcp):
    """pymavlink's TCP connection, except that a closed or reset connection is raised
    (ConnectionError) instead of printed and retried in place, which would block the
    sender; and a send the socket cannot take at once is an error, not a wait."""

    def handle_disconnect(self) -> None:
        raise ConnectionError("connection reset by the peer")

    def handle_eof(self) -> None:
        raise ConnectionError("connection closed by the peer")

    def write(self, buf: bytes) -> None:
        if self.port is None:
            raise ConnectionError("not connected")
        try:
            sent = self.port.send(buf)
        except BlockingIOError:
            raise ConnectionError("the peer does not read (send buffer full)") from None
        except OSError as exc:
            raise ConnectionError(exc.strerror or str(exc)) from None
        if sent != len(buf):
            raise ConnectionError("the peer does not read (a partial send)")


def _connect(address: str, system: int, component: int):
    """A pymavlink connection; a TCP one as :class:`_Stream`, trying once."""
    if address.startswith("tcp:"):
        return _Stream(address[4:], source_system=system, source_component=component,
                       retries=0)  # fmt: skip
    return mavutil.mavlink_connection(address, source_system=system, source_component=component)


class MavlinkLink:
    """A pymavlink connection (``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a serial device and
    every other address pymavlink takes) that speaks as a visual-odometry component.
    ``message``: ``odometry`` sends ``ODOMETRY`` (local FRD pose, body FRD velocity,
    covariances, quality, reset counter; what PX4's EKF2 prefers), ``vision`` sends
    ``VISION_POSITION_ESTIMATE``. Sending is thread-safe and never blocks; a thread sends
    the heartbeat at ``heartbeat_hz``, answers ``TIMESYNC`` and drains incoming messages
    (an absent UDP peer costs nothing: UDP has no handshake). A connection that is lost
    (TCP closed or reset, a serial device gone) is reopened by that thread with back-off,
    ``reconnect`` s doubling up to ``reconnect_max``; meanwhile each pose is a failed send,
    counted (``failed_sends``), and the losses and reconnections are logged and counted.
    ``attitude_hz``: the rate of ``ATTITUDE`` asked of the autopilot (0: none asked; what
    it streams anyway is still read)."""

    def __init__(
        self,
        address: str,
        R_bc: np.ndarray = CAMERA_TO_BODY["forward"],
        system: int = 1,
        component: int = VIO_COMPONENT,
        heartbeat_hz: float = 1.0,
        message: str = "odometry",
        reconnect: float = 0.5,
        reconnect_max: float = 8.0,
        attitude_hz: float = 50.0,
    ) -> None:
        if message not in MESSAGES:
            raise ConfigError(f"MAVLink message {message!r}: choose {' or '.join(MESSAGES)}")
        self.message = message
        self._ids = (system, component)
        try:
            self.conn = _connect(address, system, component)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"MAVLink address {address!r}: {exc}") from None
        self.address, self.R_bc = address, R_bc
        self.attitude_hz = attitude_hz
        self.peer = PeerStatus()
        self.sent_poses = 0
        self.failed_sends = 0  # poses not sent: the connection was lost or would block
        self.connections_lost = 0
        self.reconnects = 0
        self.connected = True
        self._datagrams = address.startswith("udp")  # connectionless: never "lost"
        self._backoff = (reconnect, reconnect_max)
        self._delay, self._next_try = reconnect, 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._period = 1.0 / heartbeat_hz
        self._thread = threading.Thread(target=self._service, name="mavlink", daemon=True)
        self._thread.start()

    def send_pose(
        self,
        usec: int,
        T_wc: np.ndarray,
        cov: np.ndarray,
        reset_counter: int,
        scale: float = 1.0,
        velocity: np.ndarray | None = None,
        quality: int = 0,
    ) -> None:
        """One pose at ``usec`` (the capture time) of the metric camera pose ``T_wc``, with
        the covariance from the VO's pose optimisation (``cov``, 6×6; position scaled by
        ``scale`` as the pose was) and the odometry's reset count; ``ODOMETRY`` also
        carries the camera's world-frame ``velocity`` (6,; linear in map units, scaled by
        ``scale``; None: unknown) and the VO's ``quality`` (0–100)."""
        if self.message == "odometry":
            self._sending(self._send_odometry, usec, T_wc, cov, reset_counter, scale, velocity,
                          quality)  # fmt: skip
        else:
            self._sending(self._send_vision, usec, T_wc, cov, reset_counter, scale)

    def _sending(self, send, *args) -> None:
        """One pose out, or counted as failed (never raised, never waited for)."""
        if not self.connected:
            self.failed_sends += 1
            return
        try:
            send(*args)
        except (ConnectionError, OSError) as exc:
            self.failed_sends += 1
            if self._datagrams:
                log.debug("MAVLink %s: a send failed (%s)", self.address, exc)
            else:
                self._lost(exc)

    def _send_vision(
        self, usec: int, T_wc: np.ndarray, cov: np.ndarray, reset_counter: int, scale: float
    ) -> None:
        pose = camera_to_ned(T_wc, self.R_bc)
        x, y, z = (float(v) for v in pose.position)
        roll, pitch, yaw = (float(v) for v in pose.rpy)
        cov = covariance(cov, T_wc, self.R_bc, scale)
        with self._lock:
            self.conn.mav.vision_position_estimate_send(
                usec, x, y, z, roll, pitch, yaw, cov, reset_counter % 256
            )
            self.sent_poses += 1

    def _send_odometry(
        self,
        usec: int,
        T_wc: np.ndarray,
        cov: np.ndarray,
        reset_counter: int,
        scale: float,
        velocity: np.ndarray | None,
        quality: int,
    ) -> None:
        odo = camera_to_odometry(T_wc, velocity, self.R_bc, scale)
        mav = mavutil.mavlink
        unknown = [float("nan")] + [0.0] * 20  # the velocity's covariance is not estimated
        with self._lock:
            self.conn.mav.odometry_send(
                usec, mav.MAV_FRAME_LOCAL_FRD, mav.MAV_FRAME_BODY_FRD,
                *(float(v) for v in odo.position), [float(v) for v in odo.quaternion],
                *(float(v) for v in odo.velocity), *(float(v) for v in odo.rates),
                covariance(cov, T_wc, self.R_bc, scale), unknown, reset_counter % 256,
                mav.MAV_ESTIMATOR_TYPE_VIO, int(np.clip(quality, 0, 100)),
            )  # fmt: skip
            self.sent_poses += 1

    def _heartbeat(self) -> None:
        with self._lock:
            self.conn.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavutil.mavlink.MAV_STATE_ACTIVE,
            )

    def _lost(self, exc: BaseException) -> None:
        """The connection is gone: close it; the service thread reopens it."""
        with self._lock:
            if not self.connected:
                return
            self.connected = False
            self.connections_lost += 1
            self._delay, self._next_try = self._backoff[0], time.monotonic() + self._backoff[0]
            try:
                self.conn.close()
            except OSError:
                log.debug("MAVLink %s: closing the lost connection failed", self.address)
        log.warning("MAVLink %s: connection lost (%s); reconnecting", self.address, exc)

    def _reconnect(self) -> None:
        """One try at reopening a lost connection; the next after twice the wait."""
        if time.monotonic() < self._next_try:
            return
        try:
            conn = _connect(self.address, *self._ids)
        except (OSError, ValueError) as exc:
            self._delay = min(2 * self._delay, self._backoff[1])
            self._next_try = time.monotonic() + self._delay
            log.debug("MAVLink %s: reconnect failed (%s); next try in %.1f s",
                      self.address, exc, self._delay)  # fmt: skip
            return
        with self._lock:
            self.conn, self.connected = conn, True
            self.reconnects += 1
        log.warning("MAVLink %s: reconnected", self.address)

    def _read(self) -> None:
        while True:
            try:
                with self._lock:
                    msg = self.conn.recv_match(blocking=False)
            except UNDECODABLE as exc:  # ignored and counted: the link goes on
                self._garbage(exc)
                continue
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "BAD_DATA":  # pymavlink's robust parsing: bytes that framed nothing
                self._garbage(getattr(msg, "reason", "bad data"))
                continue
            if kind == "HEARTBEAT" and msg.get_srcComponent() != VIO_COMPONENT:
                first = self.peer.heartbeats == 0
                self.peer.heartbeats += 1
                self.peer.last_heartbeat = time.monotonic()
                self.peer.system = msg.get_srcSystem()
                self.peer.autopilot = _enum_name("MAV_AUTOPILOT", msg.autopilot)
                self.peer.system_status = _enum_name("MAV_STATE", msg.system_status)
                if first:
                    log.info(
                        "autopilot heard on %s: system %d, %s, %s", self.address,
                        self.peer.system, self.peer.autopilot, self.peer.system_status,
                    )  # fmt: skip
                    self._ask_attitude(msg.get_srcSystem(), msg.get_srcComponent())
            elif kind == "ATTITUDE":
                self._attitude(msg.roll, msg.pitch)
            elif kind == "ATTITUDE_QUATERNION":
                w, x, y, z = msg.q1, msg.q2, msg.q3, msg.q4
                roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
                self._attitude(roll, np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
            elif kind == "SYS_STATUS":
                self.peer.battery_percent = int(msg.battery_remaining)
            elif kind == "TIMESYNC" and msg.tc1 == 0:  # a request: answer with our clock
                # counted before the answer leaves: whoever has the answer sees the count
                # (counted after, a test on a loaded machine read 0 with the reply in hand)
                self.peer.timesync_answered += 1
                with self._lock:
                    self.conn.mav.timesync_send(time.time_ns(), msg.ts1)

    def _ask_attitude(self, system: int, component: int) -> None:
        """Ask the autopilot for ``ATTITUDE`` at ``attitude_hz`` (PX4 and ArduPilot
        both take ``MAV_CMD_SET_MESSAGE_INTERVAL``; one that streams it anyway is
        unchanged by the request)."""
        if self.attitude_hz <= 0:
            return
        with self._lock:
            self.conn.mav.command_long_send(
                system, component, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e6 / self.attitude_hz, 0, 0, 0, 0, 0,
            )  # fmt: skip

    def _attitude(self, roll: float, pitch: float) -> None:
        if not (np.isfinite(roll) and np.isfinite(pitch)):
            self._garbage("an attitude that is not finite")
            return
        p = self.peer
        p.roll, p.pitch, p.attitude_at = float(roll), float(pitch), time.monotonic()
        p.attitudes += 1

    def gravity(self, max_age: float = 0.2) -> np.ndarray | None:
        """Where gravity points in the camera's axes (unit, 3,) by the autopilot's newest
        attitude, if it came within ``max_age`` s (None: none, or too old)."""
        p = self.peer
        at, roll, pitch = p.attitude_at, p.roll, p.pitch
        if at is None or roll is None or pitch is None or time.monotonic() - at > max_age:
            return None
        return gravity_in_camera(roll, pitch, self.R_bc)

    def _garbage(self, why: object) -> None:
        self.peer.garbage += 1
        level = logging.WARNING if self.peer.garbage == 1 else logging.DEBUG
        log.log(level, "MAVLink %s: ignored what the peer sent (%s; %d so far)",
                self.address, why, self.peer.garbage)  # fmt: skip

    def _service(self) -> None:
        next_beat = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if not self.connected:
                self._reconnect()
            if self.connected:
                try:
                    if now >= next_beat:
                        self._heartbeat()
                        next_beat = now + self._period
                    self._read()
                except ConnectionError as exc:  # a stream closed or reset: reopen it
                    self._lost(exc)
                except OSError as exc:  # a serial device gone; on UDP a passing error
                    if self._datagrams:  # e.g. ICMP port unreachable: the peer not up yet
                        log.debug("MAVLink %s: %s", self.address, exc)
                    else:
                        self._lost(exc)
            self._stop.wait(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            if self.connected:
                self.conn.close()
