"""MAVLink 2 over loopback UDP with a real pymavlink peer."""

import time

import numpy as np
import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.link import MavlinkLink, UdpTextLink
from aeroinspect.link.mavlink import mavutil


def free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def receive(conn, kind: str, timeout: float = 3.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None:
            return msg
    return None


def test_pose_and_heartbeat_reach_the_autopilot_and_its_heartbeat_comes_back() -> None:
    port = free_port()
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1)
    link = MavlinkLink(f"udpout:127.0.0.1:{port}", message="vision")
    try:
        beat = receive(autopilot, "HEARTBEAT")
        assert beat is not None and beat.type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
        assert beat.get_srcComponent() == mavutil.mavlink.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY
        T = np.eye(4)
        T[:3, 3] = (0.5, -0.2, 2.0)  # camera: right 0.5, up 0.2, forward 2
        cov = np.diag([0.02**2] * 3 + [0.01**2] * 3)
        link.send_pose(1_700_000_000_123_456, T, cov, reset_counter=3)
        msg = receive(autopilot, "VISION_POSITION_ESTIMATE")
        assert msg is not None and msg.get_msgbuf()[0] == 0xFD  # a MAVLink 2 frame
        assert msg.usec == 1_700_000_000_123_456 and msg.reset_counter == 3
        assert np.allclose([msg.x, msg.y, msg.z], [2.0, 0.5, -0.2], atol=1e-6)
        assert np.isclose(msg.covariance[0], 0.02**2)
        autopilot.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                     mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0,
                                     mavutil.mavlink.MAV_STATE_STANDBY)  # fmt: skip
        end = time.monotonic() + 3.0
        while link.peer.heartbeats == 0 and time.monotonic() < end:
            time.sleep(0.05)
        assert link.peer.autopilot == "MAV_AUTOPILOT_PX4"
        assert link.peer.system_status == "MAV_STATE_STANDBY"
    finally:
        link.close()
        autopilot.close()


def test_an_absent_peer_never_blocks() -> None:
    link = MavlinkLink(f"udpout:127.0.0.1:{free_port()}")  # nobody listens
    text = UdpTextLink(f"127.0.0.1:{free_port()}")
    try:
        # both write to non-blocking sockets: a send to nobody returns at once, whatever
        # the machine's speed (checked as behaviour, not as a time)
        assert link.conn.port.getblocking() is False and text.sock.getblocking() is False
        for i in range(200):
            link.send_pose(i, np.eye(4), np.eye(6) * 1e-4, 0)
            text.send_pose(np.eye(4))
        assert link.sent_poses == 200  # every send accounted for, none raised
        assert text.sent + text.failed == 200
    finally:
        link.close()
        text.close()


def test_bad_addresses_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="HOST:PORT"):
        UdpTextLink("localhost")


def test_odometry_round_trip_and_timesync() -> None:
    """ODOMETRY through a real pymavlink peer: local FRD / body FRD frames, the body's
    attitude quaternion, its velocity and rates in body axes, the pose covariance, the
    velocity's marked unknown, quality and reset counter; and a TIMESYNC request answered
    with the link's clock."""
    from scipy.spatial.transform import Rotation

    port = free_port()
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1)
    link = MavlinkLink(f"udpout:127.0.0.1:{port}")
    try:
        assert receive(autopilot, "HEARTBEAT") is not None
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("y", 30, degrees=True).as_matrix()  # camera yaws right
        T[:3, 3] = (0.5, -0.2, 2.0)
        cov = np.diag([0.02**2] * 3 + [0.01**2] * 3)
        velocity = np.concatenate([T[:3, :3] @ [0.0, 0.0, 1.5], [0.0, 0.2, 0.0]])  # ahead
        link.send_pose(1_700_000_000_123_456, T, cov, 4, velocity=velocity, quality=77)
        msg = receive(autopilot, "ODOMETRY")
        mav = mavutil.mavlink
        assert msg is not None and msg.get_msgbuf()[0] == 0xFD
        assert msg.time_usec == 1_700_000_000_123_456 and msg.reset_counter == 4
        assert msg.frame_id == mav.MAV_FRAME_LOCAL_FRD
        assert msg.child_frame_id == mav.MAV_FRAME_BODY_FRD
        assert msg.estimator_type == mav.MAV_ESTIMATOR_TYPE_VIO and msg.quality == 77
        assert np.allclose([msg.x, msg.y, msg.z], [2.0, 0.5, -0.2], atol=1e-6)
        w, x, y, z = msg.q
        yaw = Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)
        assert np.allclose(yaw, [30.0, 0.0, 0.0], atol=1e-4)  # a yaw right about body z
        assert np.allclose([msg.vx, msg.vy, msg.vz], [1.5, 0.0, 0.0], atol=1e-5)  # forward
        assert np.allclose([msg.rollspeed, msg.pitchspeed, msg.yawspeed], [0, 0, 0.2], atol=1e-6)
        assert np.isclose(msg.pose_covariance[0], 0.02**2)
        assert np.isnan(msg.velocity_covariance[0])
        link.send_pose(1_700_000_000_200_000, T, cov, 4)  # no velocity yet: NaN
        msg = receive(autopilot, "ODOMETRY")
        assert msg is not None and np.isnan(msg.vx) and np.isnan(msg.yawspeed)
        before = time.time_ns()
        autopilot.mav.timesync_send(0, 123_456_789)
        reply = None
        end = time.monotonic() + 3.0
        while reply is None and time.monotonic() < end:
            got = receive(autopilot, "TIMESYNC", timeout=0.5)
            if got is not None and got.tc1 != 0:
                reply = got
        assert reply is not None and reply.ts1 == 123_456_789
        assert before <= reply.tc1 <= time.time_ns()
        assert link.peer.timesync_answered >= 1
    finally:
        link.close()
        autopilot.close()


def test_the_autopilots_attitude_is_asked_for_and_gives_gravity_in_the_camera() -> None:
    """When the autopilot is first heard the link asks for ATTITUDE
    (MAV_CMD_SET_MESSAGE_INTERVAL at ``attitude_hz``); its roll and pitch, or those of an
    ATTITUDE_QUATERNION, become where gravity points in the camera; an old one is none."""
    from scipy.spatial.transform import Rotation

    from aeroinspect.link.frames import gravity_in_camera

    port = free_port()
    autopilot = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1,
                                           source_component=1)  # fmt: skip
    link = MavlinkLink(f"udpout:127.0.0.1:{port}", attitude_hz=40.0)
    mav = mavutil.mavlink
    try:
        assert receive(autopilot, "HEARTBEAT") is not None
        assert link.gravity() is None  # nothing heard yet
        autopilot.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0,
                                     mav.MAV_STATE_ACTIVE)  # fmt: skip
        ask = receive(autopilot, "COMMAND_LONG")
        assert ask is not None and ask.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL
        assert ask.param1 == mav.MAVLINK_MSG_ID_ATTITUDE and ask.param2 == 25_000  # µs
        assert (ask.target_system, ask.target_component) == (1, 1)

        def heard(n: int) -> None:
            end = time.monotonic() + 3.0
            while link.peer.attitudes < n and time.monotonic() < end:
                time.sleep(0.02)
            assert link.peer.attitudes >= n

        autopilot.mav.attitude_send(1000, 0.1, -0.2, 1.0, 0.0, 0.0, 0.0)
        heard(1)
        assert np.allclose(link.gravity(), gravity_in_camera(0.1, -0.2))
        # nose down, right wing down: gravity ahead and to the right of the image's down
        assert np.allclose(link.gravity(), [0.09784, 0.97517, 0.19867], atol=1e-5)
        x, y, z, w = Rotation.from_euler("ZYX", [2.0, 0.3, -0.1]).as_quat()  # yaw pitch roll
        autopilot.mav.attitude_quaternion_send(2000, w, x, y, z, 0.0, 0.0, 0.0)
        heard(2)
        assert np.allclose(link.gravity(), gravity_in_camera(-0.1, 0.3), atol=1e-6)
        link.peer.attitude_at -= 1.0  # a second old
        assert link.gravity(max_age=0.2) is None and link.gravity(max_age=2.0) is not None
    finally:
        link.close()
        autopilot.close()


def test_an_unknown_message_kind_is_refused() -> None:
    with pytest.raises(ConfigError, match="odometry or vision"):
        MavlinkLink("udpout:127.0.0.1:9", message="pose")


def test_garbage_and_unknown_enums_from_the_autopilot_are_ignored_and_counted() -> None:
    """Random bytes, a frame cut short and a heartbeat with an autopilot and a state this
    pymavlink has no name for: the link counts the garbage, names the unknown values by
    number, and its thread goes on to read the valid heartbeat that follows."""
    import socket

    port = free_port()
    link = MavlinkLink(f"udpin:127.0.0.1:{port}")
    encoder = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    beat = encoder.heartbeat_encode(mavutil.mavlink.MAV_TYPE_QUADROTOR, 200, 0, 0, 99)
    valid = encoder.heartbeat_encode(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                     mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0,
                                     mavutil.mavlink.MAV_STATE_ACTIVE).pack(encoder)  # fmt: skip
    rng = np.random.default_rng(0)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:

            def until_heard(frame: bytes, beats: int) -> None:
                # resent until heard: a garbage frame's stated length may swallow the next
                end = time.monotonic() + 3.0
                while link.peer.heartbeats < beats and time.monotonic() < end:
                    peer.sendto(frame, ("127.0.0.1", port))
                    time.sleep(0.05)

            peer.sendto(valid[:7], ("127.0.0.1", port))  # a frame cut short
            for _ in range(5):
                peer.sendto(rng.integers(0, 256, 64, dtype=np.uint8).tobytes(), ("127.0.0.1", port))
            until_heard(beat.pack(encoder), 1)
            assert link.peer.autopilot == "MAV_AUTOPILOT(200)"
            assert link.peer.system_status == "MAV_STATE(99)"
            heard = link.peer.heartbeats
            until_heard(valid, heard + 1)
        assert link.peer.heartbeats > heard and link.peer.autopilot == "MAV_AUTOPILOT_PX4"
        assert link.peer.garbage >= 1  # (pymavlink may report adjacent bad bytes as one)
        assert link._thread.is_alive()
    finally:
        link.close()


def test_a_tcp_autopilot_that_goes_away_and_comes_back_is_reconnected() -> None:
    """Fault injection on the link: the autopilot's TCP end closes, and listens again a
    moment later on the same port. Sends meanwhile fail and are counted (none raises or
    blocks), the link reconnects with back-off, and poses reach the new connection."""
    import socket

    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    port = server.getsockname()[1]
    server.listen(1)
    link = MavlinkLink(f"tcp:127.0.0.1:{port}", reconnect=0.1, reconnect_max=0.4)
    pose, cov = np.eye(4), np.eye(6) * 1e-4

    def received(conn: socket.socket, wanted: int) -> int:
        """ODOMETRY messages read from ``conn`` while poses are sent, until ``wanted``."""
        parser = mavutil.mavlink.MAVLink(None)
        parser.robust_parsing = True
        conn.settimeout(0.05)
        got, end = 0, time.monotonic() + 10.0
        while got < wanted and time.monotonic() < end:
            link.send_pose(1, pose, cov, 0)
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            got += sum(m.get_type() == "ODOMETRY" for m in parser.parse_buffer(data) or [])
        return got

    try:
        first, _ = server.accept()
        assert received(first, 3) >= 3
        first.close()
        server.close()  # the autopilot is gone: nobody listens on the port
        end = time.monotonic() + 10.0
        while link.connected and time.monotonic() < end:
            link.send_pose(2, pose, cov, 0)  # closed, then reset: the link sees it
            time.sleep(0.02)
        assert not link.connected and link.connections_lost == 1
        before = link.failed_sends
        for _ in range(5):
            link.send_pose(3, pose, cov, 0)  # while disconnected: counted, not raised
        assert link.failed_sends >= before + 5
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", port))
        server.listen(1)
        server.settimeout(10.0)
        second, _ = server.accept()  # the link's service thread comes back by itself
        assert received(second, 3) >= 3
        assert link.connected and link.reconnects == 1 and link._thread.is_alive()
        second.close()
    finally:
        link.close()
        server.close()
